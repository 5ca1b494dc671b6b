"""One module per ``interact`` subcommand; each exposes ``register(subparsers)``.

Checks that several commands apply to their options are defined here once, so they read the
same everywhere (the keyframe-set option is ``interact.commands.keyframes.add_keyframes_option``).
"""

from __future__ import annotations

import math


def check_number(flag: str, value: float | None, *, above: float | None = None,
                 at_least: float | None = None, at_most: float | None = None) -> None:
    """Refuse a numeric option that is not finite or out of range, as one line
    (``--duration inf: must be finite``); None (not given) passes."""
    from common.errors import UserError

    if value is None:
        return
    if not math.isfinite(value):
        raise UserError(f"{flag} {value:g}: must be finite")
    if above is not None and not value > above:
        raise UserError(f"{flag} {value:g}: must be > {above:g}")
    if at_least is not None and value < at_least:
        raise UserError(f"{flag} {value:g}: must be >= {at_least:g}")
    if at_most is not None and value > at_most:
        raise UserError(f"{flag} {value:g}: must be <= {at_most:g}")


def add_damaged_option(p) -> None:
    """``--allow-damaged``: read a recording with damaged chunks anyway (what is lost is said
    on stderr); without it such a recording is refused, naming the damage."""
    p.add_argument("--allow-damaged", action="store_true",
                   help="a recording with damaged chunks: use what is intact (the time lost is "
                        "said on stderr) instead of refusing it")
