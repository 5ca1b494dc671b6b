"""Open a device by URL: ``scheme://TARGET?option=value&...``, or by a device TOML file.

The scheme picks the driver class: first the built-in table below, then drivers registered at
run time with :func:`register`, then other packages' entry points in the group
``interact.devices`` (``name = "package.module:DriverClass"``, the way python-can finds
``can.interface`` plugins). TARGET is driver-specific; for serial drivers it is any pyserial
URL or path (``bota:///dev/ttyUSB0``, ``bota://loop://``, ``bota://socket://host:7000``).

Query options: the driver's own (``Driver.OPTIONS``) plus the common ones (queue, tare,
tare_samples, reconnect, scale, offset, config). When TARGET is itself a URL with a query,
options the driver does not know stay on TARGET.

A device file (``configs/devices/*.toml``)::

    url = "bota:///dev/ttyUSB0"      # required
    name = "wrist sensor"            # optional
    [options]    ...                 # driver options, as in the query (query wins)
    [calibration] scale, offset, bias (1 or 6 numbers), tare = "none"|"start", tare_samples
    [mount]      target = "world"|"body"|"sensor", rotation_deg = [rx, ry, rz] or
                 quaternion = [w, x, y, z], translation = [x, y, z]
    [spec]       any DeviceSpec field (max_force, force_range, ...)
"""

from __future__ import annotations

import importlib
import importlib.metadata
import re
import urllib.parse
from dataclasses import fields
from pathlib import Path
from typing import Any

from common.configfile import CONFIG_DIR, Section, load_toml
from devices.base import COMMON_OPTIONS, Device, DeviceSpec, resolve_options
from devices.calibration import Calibration, six_vector
from devices.clock import Clock
from devices.errors import DeviceError, DeviceOptionError

ENTRY_POINT_GROUP = "interact.devices"

# scheme -> "module:Class". Add a driver of this project here (one line each).
BUILTIN: dict[str, str] = {
    "mock": "devices.mock:MockDevice",
    "bota": "devices.drivers.bota:BotaDevice",
    "robotiq-ft300": "devices.drivers.robotiq:RobotiqFT300Device",
    "optoforce": "devices.drivers.optoforce:OptoForceDevice",
    "ati-serial": "devices.drivers.ati_serial:ATISerialDevice",
    "ati-netft": "devices.drivers.ati_netft:ATINetFTDevice",
    "line": "devices.drivers.line:LineDevice",
    "spacemouse": "devices.drivers.spacemouse:SpaceMouseDevice",
    "godirect": "devices.drivers.godirect:GoDirectDevice",
    "falcon": "devices.drivers.falcon:FalconDevice",
    "diy-handle": "devices.drivers.diy_handle:DIYHandleDevice",
    "mouse": "devices.drivers.mouse:MouseDevice",
}

_runtime: dict[str, type[Device]] = {}
_URL = re.compile(r"^([A-Za-z][A-Za-z0-9+.\-]*)://(.*)$", re.S)


def register(scheme: str, cls: type[Device]) -> None:
    """Register a driver class for ``scheme`` at run time (tests, notebooks)."""
    _runtime[scheme] = cls


def _entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def schemes() -> dict[str, str]:
    """Every known scheme -> where its driver lives ('module:Class' or 'entry point ...')."""
    out = dict(BUILTIN)
    out.update({k: f"{v.__module__}:{v.__qualname__}" for k, v in _runtime.items()})
    for name, ep in _entry_points().items():
        out.setdefault(name, f"{ep.value} (entry point)")
    return out


def driver_class(scheme: str, target: str = "") -> type[Device]:
    """The driver class for ``scheme`` (and, for multi-kind schemes like mock, ``target``)."""
    if scheme in _runtime:
        cls: Any = _runtime[scheme]
    elif scheme in BUILTIN:
        module, _, attr = BUILTIN[scheme].partition(":")
        try:
            cls = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:  # e.g. a driver's optional library
            raise DeviceError(f"{scheme}://: driver {BUILTIN[scheme]} unavailable: "
                              f"{type(exc).__name__}: {exc}") from None
    else:
        ep = _entry_points().get(scheme)
        if ep is None:
            known = ", ".join(sorted(schemes()))
            raise DeviceError(f"{scheme}://: no driver for scheme {scheme!r} (known: {known})")
        try:
            cls = ep.load()
        except Exception as exc:  # noqa: BLE001 - a broken plugin must not look like a bug here
            raise DeviceError(f"{scheme}://: entry point {ep.value!r} failed to load: "
                              f"{type(exc).__name__}: {exc}") from None
    if hasattr(cls, "for_target"):
        cls = cls.for_target(target)
    if not (isinstance(cls, type) and issubclass(cls, Device)):
        raise DeviceError(f"{scheme}://: {cls!r} is not a devices.Device subclass")
    return cls


def parse_url(url: str) -> tuple[str, str, dict[str, str]]:
    """Split ``scheme://target?query`` into (scheme, target, query); query values are str."""
    m = _URL.match(url.strip())
    if not m:
        raise DeviceError(f"{url!r}: not a device URL (expected scheme://target, "
                          "e.g. bota:///dev/ttyUSB0 or mock://sine)")
    scheme, rest = m.group(1).lower(), m.group(2)
    target, _, query = rest.partition("?")
    if "://" in target and "?" in rest:
        # a nested URL with its own query: options are split out later by name
        return scheme, rest, {}
    try:
        pairs = urllib.parse.parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query))
    except ValueError:
        raise DeviceError(f"{url!r}: malformed query {query!r} (expected key=value&...)") from None
    return scheme, urllib.parse.unquote(target), dict(pairs)


def _split_nested(target: str, cls: type[Device]) -> tuple[str, dict[str, str]]:
    """For ``bota://socket://h:1?logging=debug&baud=9600``: take our options off the query."""
    inner, _, query = target.partition("?")
    ours: dict[str, str] = {}
    theirs = []
    known = {o.name for o in cls.OPTIONS} | {o.name for o in COMMON_OPTIONS} | _CAL_KEYS
    for k, v in urllib.parse.parse_qsl(query, keep_blank_values=True):
        (ours.__setitem__(k, v) if k in known else theirs.append((k, v)))
    if theirs:
        inner += "?" + urllib.parse.urlencode(theirs)
    return inner, ours


_CAL_KEYS = {"scale", "offset", "config"}


def _numbers(text: str, where: str, key: str) -> float | list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise DeviceOptionError(f"{where}: option {key}={text!r}: must be a number or "
                                "6 comma-separated numbers") from None
    if len(vals) not in (1, 6):
        raise DeviceOptionError(f"{where}: option {key}={text!r}: give 1 or 6 numbers")
    return vals[0] if len(vals) == 1 else vals


def device_file(path: str | Path) -> Path:
    """Resolve a device file name: as given, else under configs/devices/."""
    p = Path(path)
    if p.is_file():
        return p
    alt = CONFIG_DIR / "devices" / p.name
    if alt.is_file():
        return alt
    raise DeviceError(f"{path}: device file not found (looked here and in {alt.parent})")


def create(url: str, *, clock: Clock | None = None, name: str | None = None,
           spec: dict[str, Any] | None = None, **options: Any) -> Device:
    """Build (but do not open) the device for a URL or a device TOML file.

    ``options`` override the query; ``spec`` overrides DeviceSpec fields (as ``[spec]``)."""
    file_section: Section | None = None
    if url.endswith(".toml") and "://" not in url:
        file_section = load_toml(device_file(url))
        source = url
        url = file_section.str("url")
    else:
        source = url
    scheme, target, query = parse_url(url)
    cls = driver_class(scheme, target)
    if "://" in target and "?" in target:
        target, query = _split_nested(target, cls)
    query.update({k: v for k, v in options.items()})
    if "config" in query:
        if file_section is not None:
            raise DeviceOptionError(f"{source}: config= inside a device file")
        file_section = load_toml(device_file(str(query.pop("config"))))

    file_opts: dict[str, Any] = {}
    calibration = Calibration()
    spec_from_file: dict[str, Any] = {}
    tare_cfg: dict[str, Any] = {}
    if file_section is not None:
        name = name or file_section.str("name", "") or None
        opt_sec = file_section.table("options")
        file_opts = {k: opt_sec.data[k] for k in opt_sec.keys()}
        cal_sec = file_section.table("calibration")
        mount_sec = file_section.table("mount")
        try:
            calibration = Calibration.from_sections(cal_sec, mount_sec)
        except ValueError as exc:
            raise DeviceOptionError(f"{file_section.origin}: {exc}") from None
        if cal_sec.has("tare"):
            tare_cfg["tare"] = cal_sec.str("tare", choices=("none", "start"))
        if cal_sec.has("tare_samples"):
            tare_cfg["tare_samples"] = cal_sec.int("tare_samples", min=1)
        cal_sec.check_unknown()
        mount_sec.check_unknown()
        spec_sec = file_section.table("spec")
        spec_from_file = _read_spec(spec_sec)
        spec_sec.check_unknown()
        file_section.check_unknown()

    spec = {**spec_from_file, **(spec or {})}
    merged: dict[str, Any] = {**file_opts, **tare_cfg, **query}
    where = source
    for key in ("scale", "offset"):
        if key in merged:
            v = merged.pop(key)
            try:
                setattr(calibration, key, six_vector(
                    _numbers(v, where, key) if isinstance(v, str) else v, key))
            except ValueError as exc:
                raise DeviceOptionError(f"{where}: {exc}") from None
    common = {o.name: o for o in COMMON_OPTIONS}
    common_vals = {k: common[k].convert(merged.pop(k), where) for k in list(merged)
                   if k in common}
    resolved = resolve_options(cls, merged, where)
    return cls(target, options=resolved, calibration=calibration, clock=clock, spec=spec,
               name=name, url=url,
               queue_size=common_vals.get("queue", 10_000),
               tare=common_vals.get("tare", "none"),
               tare_samples=common_vals.get("tare_samples", 100),
               reconnect=common_vals.get("reconnect", True))


def open(url: str, *, clock: Clock | None = None, name: str | None = None,
         spec: dict[str, Any] | None = None, **options: Any) -> Device:
    """Build and open the device: ``with devices.open("mock://sine") as dev: ...``."""
    return create(url, clock=clock, name=name, spec=spec, **options).open()


def _read_spec(sec: Section) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in fields(DeviceSpec):
        if not sec.has(f.name):
            continue
        if f.name in ("force_range", "torque_range"):
            out[f.name] = sec.vector(f.name, 3)
            if min(out[f.name]) <= 0:  # a magnitude: <= 0 would make every sample invalid
                raise sec.error(f.name, "each axis's range must be > 0")
        elif f.name in ("workspace_min", "workspace_max"):
            out[f.name] = sec.vector(f.name, 3)
        else:
            out[f.name] = sec.float(f.name, min=0.0)
    lo, hi = out.get("workspace_min"), out.get("workspace_max")
    if lo is not None and hi is not None and any(a >= b for a, b in zip(lo, hi, strict=True)):
        raise sec.error("workspace_max", "must exceed workspace_min on every axis")
    return out
