"""What a session is made of: its options, and the session config they are read from.

A session config is a simulation config (configs/paper.toml by default) that may also hold
``[session]`` (loop and recording settings, declared once in :class:`LoopSettings` and
:class:`RecordSettings`), ``[coupling]`` (over configs/coupling.toml) and ``[[device]]``
tables (``url``, route keys, ``[device.coupling]``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from common.configfile import Section, load_toml, parse_toml_text, resolve_config
from common.errors import ConfigError, UserError
from common.settings import read_settings, setting
from interact.loop import DEFAULT_MAX_CATCHUP, DEFAULT_SPIN_US
from interact.router import Route, split_fragment
from sim.config import DEFAULT_CONFIG, SimConfig, config_from_section
from sim.coupling import CouplingConfig, coupling_config, load_coupling_config

SESSION_TABLES = ("session", "device", "coupling")


@dataclass(frozen=True)
class LoopSettings:
    spin_us: float = setting(DEFAULT_SPIN_US, min=0.0, max=10_000.0, unit="us",
                             doc="spin this long before each tick (after sleeping)")
    max_catchup: int = setting(DEFAULT_MAX_CATCHUP, min=0, max=10_000,
                               doc="late ticks run back to back, then dropped")
    realtime: bool = setting(True, doc="ask for SCHED_FIFO (wall clock only; falls back "
                                       "quietly)")
    snapshot_every: int = setting(4, min=1, doc="ticks at least between shared-memory "
                                                "snapshots (each one a reader asked for)")


@dataclass(frozen=True)
class RecordSettings:
    state_rate_hz: float = setting(100.0, min=0.1, max=100_000.0, unit="Hz",
                                   doc="/characters/state messages per simulated second")
    scene_rate_hz: float = setting(30.0, min=0.1, max=1000.0, unit="Hz",
                                   doc="Foxglove's /foxglove/transforms, /foxglove/scene and "
                                       "/characters/plot messages per simulated second")
    flush_ms: float = setting(50.0, min=1.0, max=10_000.0, unit="ms",
                              doc="chunk length: what SIGKILL can lose at most")
    max_samples_per_tick: int = setting(1000, min=1, doc="per device and tick: the newest are "
                                                         "applied and written, the rest counted")


@dataclass(frozen=True)
class DeviceEntry:
    """A device of the session: a URL (or device file) and its route; ``feed`` replaces
    opening the URL (replay). A handle or pose input acts through a proxy instead of the
    route, coupled by ``coupling`` (None: the session's). ``armed_by`` names the session
    command that switches the device on and off (the window's ``impacts`` key): it stays
    closed until then."""

    url: str
    route: Route = field(default_factory=Route)
    feed: Any = None  # a callable(clock) -> Device, used instead of devices.create(url)
    coupling: CouplingConfig | None = None
    armed_by: str | None = None


@dataclass
class SessionOptions:
    sim: SimConfig
    n_characters: int = 1
    devices: list[DeviceEntry] = field(default_factory=list)
    clock: str = "wall"  # "wall" or "sim"
    speed: float | None = 1.0  # sim clock: pace at this multiple of real time; None = AFAP
    duration: float | None = None  # s (wall for the wall clock, simulated otherwise)
    max_ticks: int | None = None
    record: str | None = None
    loop: LoopSettings = field(default_factory=LoopSettings)
    rec: RecordSettings = field(default_factory=RecordSettings)
    commands_at: list[tuple[int, str]] = field(default_factory=list)  # replayed commands
    coupling: CouplingConfig | None = None  # handles' default; None: session_coupling(sim)
    trajectory_out: str | None = None  # the trajectory CSV of sim/trajectory.py
    trajectory_rate_hz: float = 100.0
    foxglove: str | None = None  # HOST:PORT: serve the session to Foxglove (interact.foxglove)
    source: str = "live"
    argv: list[str] = field(default_factory=list)
    rate_choice: dict[str, Any] = field(default_factory=dict)  # interact.rate: measured, chosen


def split_session_config(root: Section) -> tuple[Section, Section, list[Section]]:
    """(simulation part, [session] table, [[device]] tables) of a config file's root."""
    sim_data = {k: v for k, v in root.data.items() if k not in SESSION_TABLES}
    sim_root = Section(sim_data, root.origin, "")
    return sim_root, root.table("session"), root.tables("device")


def load_session_config(path: str | None, text: str | None = None,
                        origin: str = "") -> tuple[SimConfig, Section, list[Section]]:
    """The simulation config plus the session's own tables, from a file or embedded text.

    A session config is a simulation config (configs/paper.toml by default) that may also
    hold ``[session]`` (loop and recording settings) and ``[[device]]`` tables (``url`` and
    route keys); the whole text is kept so recordings embed it. Embedded text is a
    recording's config: settings retired since it was made are skipped there."""
    recorded = text is not None
    if text is None:
        p = resolve_config(path, DEFAULT_CONFIG)
        root = load_toml(p)
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{p}: cannot read: {exc}") from None
        origin = str(p)
    else:
        root = parse_toml_text(text, origin)
    sim_root, sess, devs = split_session_config(root)
    cfg = replace(config_from_section(sim_root, recorded=recorded), source=origin, text=text)
    return cfg, sess, devs


def loop_settings(sess: Section) -> tuple[LoopSettings, RecordSettings, float | None]:
    """Read ``[session]``: loop and recording settings, and ``rate_hz`` (None = 1 / dt)."""
    rate = sess.float("rate_hz", 0.0, min=0.0, max=100_000.0) or None
    loop = read_settings(LoopSettings, sess, strict=False)
    rec = read_settings(RecordSettings, sess, strict=False)
    sess.check_unknown()
    return loop, rec, rate


def session_coupling(cfg: SimConfig) -> CouplingConfig:
    """The handles' coupling: configs/coupling.toml's ``[coupling]``, with the keys of the
    session config's own ``[coupling]`` table (if it has one) over it."""
    base = load_coupling_config()
    if not cfg.text:
        return base
    root = parse_toml_text(cfg.text, cfg.source)
    return coupling_config(root.table("coupling"), base) if root.has("coupling") else base


def device_entries(urls: Sequence[str], tables: Sequence[Section], n_characters: int,
                   coupling: CouplingConfig | None = None) -> list[DeviceEntry]:
    """Devices from ``[[device]]`` tables, then from ``--device URL#route`` arguments. A
    table's ``[device.coupling]`` sets that handle's coupling keys over ``coupling``."""
    out = []
    for t in tables:
        url = t.str("url")
        own = None
        if t.has("coupling"):
            own = coupling_config(t.table("coupling"), coupling)
        route = Route.from_mapping({k: v for k, v in t.data.items()
                                    if k not in ("url", "coupling")}, t.where(), n_characters)
        out.append(DeviceEntry(url, route, coupling=own))
    for given in urls:
        url, frag = split_fragment(given)
        out.append(DeviceEntry(url, Route.from_mapping(frag, f"--device {given!r}",
                                                       n_characters)))
    return out


def with_rate(cfg: SimConfig, rate_hz: float | None) -> SimConfig:
    """The loop runs one world step per tick: a rate sets the step to 1 / rate."""
    if rate_hz is None:
        return cfg
    dt = 1.0 / rate_hz
    if not 1e-5 <= dt <= 0.02:
        raise UserError(f"rate {rate_hz:g} Hz: the step 1/rate must be 1e-05 to 0.02 s")
    return replace(cfg, world=replace(cfg.world, dt=dt))
