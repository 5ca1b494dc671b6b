"""``interact export FILE.mcap --csv DIR``: one CSV file per recorded channel."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="a recording as CSV files (one per channel)",
                       description=__doc__.splitlines()[0])
    p.add_argument("file", metavar="FILE.mcap")
    p.add_argument("--csv", required=True, metavar="DIR", help="write the CSV files here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from interact.export import export_csv
    from interact.recorder import read_recording

    rec = read_recording(args.file)
    for path, rows in export_csv(rec, args.csv):
        print(f"{path}: {rows} rows")
    if rec.truncated:
        print(f"note: {args.file} was cut short (no clean close); exported what it holds")
    return 0
