"""A module-wide stand-in that tests install for one ``with`` block.

:mod:`devices.hidio` (the ``hid`` module) and :mod:`devices.usbio` (the pyusb backend) both
let a test or notebook swap the library a driver talks through without passing it down to the
driver: each keeps one :class:`Override` and exposes its :meth:`Override.using` as
``using``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any


class Override:
    """One replaceable value: None until :meth:`using` installs one."""

    def __init__(self) -> None:
        self.value: Any = None

    @contextlib.contextmanager
    def using(self, value: Any) -> Iterator[Any]:
        """Install ``value`` inside the ``with`` block (nested blocks restore the outer one)."""
        old, self.value = self.value, value
        try:
            yield value
        finally:
            self.value = old

    def pick(self, given: Any = None) -> Any:
        """``given`` (a driver's own ``?emulate=`` fake) if there is one, else the installed
        value; None when neither is set."""
        return given if given is not None else self.value
