"""``interact bench TARGET [--json]``: the project's benchmarks, one per subsystem.

Each target is a module of the subsystem that owns the code being measured, with
``run(args) -> dict`` (the JSON object its issue specifies) and ``format_table(result) -> str``.
Modules are imported only when their benchmark runs, so ``interact --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import json
from collections.abc import Callable

from interact.commands.keyframes import add_keyframes_option

# target name -> (module, help, extra options: (flag, add_argument kwargs) or a function that
# adds a shared option to the parser).
Option = tuple[str, dict] | Callable[[argparse.ArgumentParser], None]
TARGETS: dict[str, tuple[str, str, tuple[Option, ...]]] = {
    "sim": ("sim.bench", "physics + controller steps per second vs bare mujoco.mj_step", (
        ("--seconds", {"type": float, "default": 1.0, "metavar": "S",
                       "help": "seconds per measurement"}),
    )),
    "pose": ("sim.keyframes_bench", "keyframe poses per second for 1, 100, 1000 characters", (
        ("--seconds", {"type": float, "default": 0.5, "metavar": "S",
                       "help": "seconds per measurement"}),
        add_keyframes_option,
    )),
    "render": ("render.bench", "frames per second for 1, 100, 1000 characters at 1280x720", (
        ("--seconds", {"type": float, "default": 2.0, "metavar": "S",
                       "help": "seconds per character count"}),
        ("--size", {"default": "1280x720", "metavar": "WxH", "help": "frame size in pixels"}),
        ("--samples", {"type": int, "default": 0, "metavar": "N",
                        "help": "MSAA samples per pixel (live view: 0)"}),
        ("--counts", {"default": "1,100,1000", "metavar": "N,N,...",
                       "help": "character counts measured"}),
    )),
    "devices": ("devices.bench", "frames decoded per second per device protocol", (
        ("--frames", {"type": int, "default": 50_000, "metavar": "N",
                       "help": "frames decoded per protocol"}),
        ("--chunk", {"type": int, "default": 4096, "metavar": "BYTES", "help": "bytes per read"}),
    )),
    "haptics": ("interact.bench_haptics", "coupling cost per step, Falcon kinematics per "
                "sample, HID/serial handle decoders", (
                    ("--seconds", {"type": float, "default": 0.5, "metavar": "S",
                                   "help": "seconds per measurement"}),
                )),
    "loop": ("interact.bench_loop", "the 1 kHz loop's timing and device-to-world latency, idle "
             "and while rendering", (
                 ("--seconds", {"type": float, "default": 10.0, "metavar": "S",
                                  "help": "seconds per run"}),
             )),
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run a benchmark", description=__doc__.splitlines()[0])
    targets = p.add_subparsers(dest="target", metavar="TARGET", required=True)
    for name, (module_name, help_text, options) in TARGETS.items():
        tp = targets.add_parser(name, help=help_text, description=help_text)
        tp.add_argument("--json", action="store_true", help="print one JSON object")
        for option in options:
            if callable(option):
                option(tp)
            else:
                tp.add_argument(option[0], **option[1])
        tp.set_defaults(func=_run, bench_module=module_name)


def _run(args: argparse.Namespace) -> int:
    module = importlib.import_module(args.bench_module)
    result = module.run(args)
    print(json.dumps(result) if args.json else module.format_table(result))
    return 0
