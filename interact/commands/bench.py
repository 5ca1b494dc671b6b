"""``interact bench TARGET [--json]``: the project's benchmarks, one per subsystem.

Each target is a function ``run(args) -> dict`` in the subsystem that owns the code being
measured; it returns the JSON object the issue specifies and a human table is printed from it.
"""

from __future__ import annotations

import argparse
import importlib
import json

# target name -> (module, help). The module has ``add_arguments(parser)`` (optional),
# ``run(args) -> dict`` and ``format_table(result) -> str``.
TARGETS: dict[str, tuple[str, str]] = {
    "sim": ("sim.bench", "physics + controller steps per second vs bare mujoco.mj_step"),
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run a benchmark", description=__doc__.splitlines()[0])
    targets = p.add_subparsers(dest="target", metavar="TARGET", required=True)
    for name, (module_name, help_text) in TARGETS.items():
        tp = targets.add_parser(name, help=help_text)
        tp.add_argument("--json", action="store_true", help="print one JSON object")
        module = importlib.import_module(module_name)
        if hasattr(module, "add_arguments"):
            module.add_arguments(tp)
        tp.set_defaults(func=_run, bench_module=module)


def _run(args: argparse.Namespace) -> int:
    result = args.bench_module.run(args)
    if args.json:
        print(json.dumps(result))
    else:
        print(args.bench_module.format_table(result))
    return 0
