"""Vendor SDK packages for the haptic drivers that talk through one (``touch://`` through
pyOpenHaptics, ``forcedimension://`` through forcedimension-core): where the module comes
from, and one line saying what to install when it cannot be imported.

A driver never imports its vendor package itself: it calls :func:`sdk`, which returns, in
order, the fake the driver was given (its ``?emulate=1`` option), one installed with
:func:`using` (tests, notebooks), else the real package's modules as attributes of one
namespace (``.hd`` and ``.hd_callback``; ``.dhd``). A fake
(``devices.emulators.openhaptics``, ``devices.emulators.forcedimension``) offers the
package's calls, so the driver code above it is the code that runs against hardware.
Both packages load the vendor's C library (libHD, libdrd) when imported, so "installed but
the SDK is missing" is the common failure; the message says which of the two it is.
"""

from __future__ import annotations

import importlib
import types
from dataclasses import dataclass
from typing import Any

from devices.errors import DeviceError
from devices.override import Override


@dataclass(frozen=True)
class VendorSdk:
    """One vendor package: what to import, the pip extra that brings it, the C SDK it needs."""

    modules: tuple[str, ...]  # imported, each reachable by its last name component
    package: str  # the PyPI name
    extra: str  # interact[EXTRA]
    native: str  # what the package loads at import time and where it comes from


OPENHAPTICS = VendorSdk(("pyOpenHaptics.hd", "pyOpenHaptics.hd_callback"), "pyOpenHaptics",
                        "touch", "libHD.so (3D Systems' OpenHaptics and Touch device driver)")
FORCEDIMENSION = VendorSdk(("forcedimension_core.dhd",), "forcedimension-core",
                           "forcedimension", "libdrd from the Force Dimension SDK (FDSDK)")

_overrides: dict[str, Override] = {OPENHAPTICS.package: Override(),
                                   FORCEDIMENSION.package: Override()}


def using(sdk_: VendorSdk, fake: Any) -> Any:
    """``with vendor.using(vendor.OPENHAPTICS, fake):`` makes :func:`sdk` return ``fake``."""
    return _overrides[sdk_.package].using(fake)


def sdk(which: VendorSdk, owner: str, fake: Any = None) -> Any:
    """The vendor module for ``owner`` (a URL): a fake if one is given or installed, else
    the package; a missing package or C SDK is one :class:`DeviceError` line."""
    chosen = _overrides[which.package].pick(fake)
    if chosen is not None:
        return chosen
    top = which.modules[0].partition(".")[0]
    try:
        return types.SimpleNamespace(**{m.rpartition(".")[2]: importlib.import_module(m)
                                        for m in which.modules})
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.partition(".")[0] == top:
            raise DeviceError(f"{owner}: needs the {which.package} package: pip install "
                              f"'interact[{which.extra}]'") from None
        raise DeviceError(f"{owner}: {which.package} failed to import: {exc}") from None
    except (ImportError, OSError) as exc:  # the package is there, its C library is not
        raise DeviceError(f"{owner}: {which.package} is installed but cannot load "
                          f"{which.native} ({exc}); install it, or try ?emulate=1") from None
