"""``interact devices list|read|udev``: what is plugged in, what a device sends, udev rules."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time

import numpy as np

from interact.commands import check_number


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("devices", help="list devices, read samples from one, print udev rules",
                       description=__doc__.splitlines()[0])
    actions = p.add_subparsers(dest="devices_action", metavar="ACTION", required=True)

    lp = actions.add_parser("list", help="driver schemes, serial ports, HID and USB devices")
    lp.add_argument("--json", action="store_true", help="print one JSON object")
    lp.set_defaults(func=_list)

    rp = actions.add_parser("read", help="print samples from a device URL or device file")
    rp.add_argument("url", metavar="URL",
                    help="e.g. bota:///dev/ttyUSB0, mock://sine, configs/devices/bota.toml")
    rp.add_argument("--count", "-n", type=int, default=None, metavar="N",
                    help="stop after N samples")
    rp.add_argument("--seconds", "-s", type=float, default=None, metavar="S",
                    help="stop after S seconds")
    rp.add_argument("--timeout", type=float, default=5.0, metavar="S",
                    help="fail when a connected device sends nothing for S seconds (default 5)")
    rp.add_argument("--json", action="store_true", help="one JSON object per sample")
    rp.add_argument("--tare", action="store_true", help="tare before printing")
    rp.set_defaults(func=_read)

    up = actions.add_parser("udev", help="print the udev rules for every known USB id")
    up.set_defaults(func=_udev)


def _describe_drivers() -> list[dict[str, str]]:
    from devices.errors import DeviceError
    from devices.registry import driver_class, schemes

    out = []
    for scheme, where in sorted(schemes().items()):
        try:
            cls = driver_class(scheme, "sine" if scheme == "mock" else "")
            desc = (cls.description if scheme != "mock"
                    else "mock devices: impacts, random-impacts, constant, sine, handle")
            kind = cls.kind if scheme != "mock" else "force/handle"
        except DeviceError as exc:
            desc, kind = f"unavailable: {exc}", "?"
        out.append({"scheme": scheme, "kind": kind, "description": desc, "module": where})
    return out


def _list(args: argparse.Namespace) -> int:
    from devices import discovery

    drivers = _describe_drivers()
    ports = discovery.serial_ports()
    hids, hid_note = discovery.hid_devices()
    usbs, usb_note = discovery.usb_devices()
    if args.json:
        print(json.dumps({"drivers": drivers, "serial_ports": ports, "hid_devices": hids,
                          "usb_devices": usbs, "notes": [n for n in (hid_note, usb_note) if n]}))
        return 0
    print("Drivers (URL schemes):")
    for d in drivers:
        print(f"  {d['scheme'] + '://':18s} {d['kind']:12s} {d['description']}")
    print("Serial ports:" if ports else "Serial ports: none found")
    for p in ports:
        ids = f"{p['vid']:04x}:{p['pid']:04x}" if p["vid"] is not None else "-"
        extra = f"  -> {p['url']}" if p["url"] else ""
        print(f"  {p['device']:20s} {ids:10s} sn={p['serial_number'] or '-'}  "
              f"{p['known_as'] or p['description'] or ''}{extra}")
    print("HID devices:" if hids else f"HID devices: none found{_note(hid_note)}")
    for h in hids:
        extra = f"  -> {h['url']}" if h["url"] else ""
        print(f"  {h['vid']:04x}:{h['pid']:04x} usage {h['usage_page']:#06x}/{h['usage']:#04x} "
              f"sn={h['serial_number'] or '-'}  {h['known_as'] or h['product'] or ''}  "
              f"{h['path']}{extra}")
    print("USB devices:" if usbs else f"USB devices: none found{_note(usb_note)}")
    for u in usbs:
        extra = f"  -> {u['url']}" if u["url"] else ""
        print(f"  bus {u['bus']:03d} addr {u['address']:03d} {u['vid']:04x}:{u['pid']:04x}  "
              f"{u['known_as'] or ''}{extra}")
    print("No hardware? Try a mock (interact devices read mock://sine) or an emulator "
          "(interact emulate bota).")
    return 0


def _note(note: str | None) -> str:
    return f" ({note})" if note else ""


def _fmt(v: np.ndarray) -> str:
    return "[" + " ".join(f"{x:9.4f}" for x in np.asarray(v).tolist()) + "]"


def _text(sample, t0_ns: int) -> str:
    t = (sample.t_arrival_ns - t0_ns) * 1e-9
    flag = "ok " if sample.valid else "BAD"
    if sample.kind == "force":
        body = f"F={_fmt(sample.force)} N  T={_fmt(sample.torque)} N·m"
    else:
        body = f"p={_fmt(sample.position)} m  buttons={sample.buttons:#x}"
        if sample.kind == "handle":
            body += f"  v={_fmt(sample.velocity)} m/s  Fcmd={_fmt(sample.force_command)} N"
    why = f"  ({sample.extras.get('invalid')})" if not sample.valid else ""
    return f"{t:10.4f} {flag} {body}{why}"


def _read(args: argparse.Namespace) -> int:
    import devices
    from devices.errors import DeviceError
    from interact.channels.samples import message

    check_number("--count", args.count, at_least=1)
    check_number("--seconds", args.seconds, above=0)
    check_number("--timeout", args.timeout, above=0)
    dev = devices.create(args.url)
    signal.signal(signal.SIGTERM, _interrupt)  # kill: the same counters line as Ctrl-C
    dev.open()
    t0 = dev.opened_ns
    n = 0
    last = time.monotonic()
    start = last
    try:
        if args.tare:
            bias = dev.tare()
            print(f"# tared: bias {_fmt(bias)}", file=sys.stderr)
        while args.count is None or n < args.count:
            s = dev.read(timeout=0.1)
            for e in dev.poll_events():
                print(f"# {e.kind}: {e.message}", file=sys.stderr, flush=True)
            now = time.monotonic()
            if s is not None:
                n += 1
                last = now
                print(json.dumps(message(s, None, t0_ns=t0)) if args.json else _text(s, t0),
                      flush=True)
            elif dev.connected and now - last > args.timeout:
                raise DeviceError(f"{dev.url}: no sample for {args.timeout:g} s "
                                  "(use --timeout to wait longer)")
            if args.seconds is not None and now - start >= args.seconds:
                break
    except KeyboardInterrupt:
        pass
    finally:
        dev.close()
        # samples = what was printed; received = what the device delivered (more may be
        # queued when --count stops the printing)
        seen = dev.counters.as_dict()
        seen = {"samples": n, "received": seen.pop("samples"), **seen}
        counters = " ".join(f"{k}={v:.1f}" if isinstance(v, float) else f"{k}={v}"
                            for k, v in seen.items() if v is not None)
        print(f"# {dev.url}: {counters}", file=sys.stderr)
    return 0


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _udev(args: argparse.Namespace) -> int:
    from devices.discovery import udev_rules

    sys.stdout.write(udev_rules())
    return 0
