"""``interact emulate DRIVER``: a device emulator on a pty (or loopback UDP) to try a driver."""

from __future__ import annotations

import argparse
import signal
import threading

from interact.commands import check_number


def register(sub: argparse._SubParsersAction) -> None:
    from devices.emulators import EMULATORS

    p = sub.add_parser("emulate", help="run a device emulator and print the port to open",
                       description=__doc__.splitlines()[0])
    p.add_argument("driver", metavar="DRIVER", choices=sorted(EMULATORS),
                   help=f"one of: {', '.join(sorted(EMULATORS))}")
    p.add_argument("--faults", default="",
                   help="per-frame fault probabilities, e.g. garbage=0.01,bad_checksum=0.01,"
                        "truncate=0.01,status=0.01,nan=0.01,range=0.01,hangup_after=5,"
                        "hangup_for=1")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="stream frames per second (Hz; default: the device's)")
    p.add_argument("--seed", type=int, default=0, help="fault random seed")
    p.add_argument("--link", default=None, help="path of the pty symlink (serial emulators)")
    p.add_argument("--port", type=int, default=0, help="UDP port (ati-netft; 0 = any free)")
    p.add_argument("-o", "--option", action="append", default=[], metavar="KEY=VALUE",
                   help="emulator option, e.g. axes=6 (optoforce), format=hx711 (line)")
    p.add_argument("--seconds", type=float, default=None, metavar="S",
                   help="stop after S seconds (default: Ctrl-C)")
    p.set_defaults(func=_run)


def _value(text: str) -> object:
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def _run(args: argparse.Namespace) -> int:
    from common.errors import UserError
    from devices.emulators import emulator_class
    from devices.emulators.base import Faults, UdpEmulator

    check_number("--rate", args.rate, above=0, at_most=100_000)
    check_number("--seconds", args.seconds, at_least=0)  # 0: start, then stop at once
    check_number("--port", args.port, at_least=0, at_most=65535)
    cls = emulator_class(args.driver)
    try:
        faults = Faults.parse(args.faults)
    except ValueError as exc:
        raise UserError(f"--faults: {exc}") from None
    kw: dict[str, object] = {"faults": faults, "seed": args.seed}
    if args.rate is not None:
        kw["rate_hz"] = args.rate
    for opt in args.option:
        key, sep, value = opt.partition("=")
        if not sep:
            raise UserError(f"-o {opt!r}: expected KEY=VALUE")
        kw[key.strip()] = _value(value.strip())
    try:
        if issubclass(cls, UdpEmulator):
            emu = cls(port=args.port, **kw)
        else:
            emu = cls(args.link, **kw)
    except (TypeError, ValueError) as exc:
        raise UserError(f"emulate {args.driver}: {exc}") from None
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGHUP):  # the link is removed on the way out
        signal.signal(sig, lambda *_: stop.set())
    with emu:
        print(f"{args.driver} emulator on {emu.port}", flush=True)
        print(f"open it with:  interact devices read '{emu.driver_url()}'", flush=True)
        print("Ctrl-C to stop", flush=True)
        try:
            stop.wait(args.seconds)
        except KeyboardInterrupt:
            pass
    sent = ", ".join(f"{k}={v}" for k, v in sorted(emu.injected.items())) or "nothing"
    print(f"sent: {sent}", flush=True)
    return 0
