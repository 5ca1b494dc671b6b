"""``interact plot FILE [--out PNG]``: forces, tilt and controller state over time."""

from __future__ import annotations

import argparse
from pathlib import Path

from interact.commands import add_damaged_option


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="plot a recording or trajectory CSV to a PNG",
                       description=__doc__.splitlines()[0])
    p.add_argument("file", metavar="FILE", help="FILE.mcap (a recording) or a trajectory CSV")
    p.add_argument("--out", metavar="PNG", help="default: FILE with .png")
    p.add_argument("--characters", type=int, default=6, metavar="N",
                   help="plot at most N characters (default 6)")
    add_damaged_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from common.errors import UserError
    from common.paths import check_not_input
    from interact.plot import plot, series_from_recording, series_from_trajectory

    path = Path(args.file)
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    check_not_input(args.out, {"FILE": path}, "--out")
    with path.open("rb") as f:
        is_mcap = f.read(8) == b"\x89MCAP0\r\n"
    series = series_from_recording(path, args.allow_damaged) if is_mcap \
        else series_from_trajectory(path)
    out = plot(series, args.out or path.with_suffix(".png"), max(1, args.characters))
    print(f"wrote {out}")
    return 0
