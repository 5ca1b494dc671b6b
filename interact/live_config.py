"""Live editing of the session config (paper §5.3's loop, for the physics): save, look.

The window watches the config file its session was started with (:class:`LiveConfig`).
When it is saved, it is read and validated again within ``common.watch.POLL_S``. A good file
goes to the session as the ``config`` command (:func:`config_command`: the whole text,
recorded and replayed like the other commands); the session hands the world what a running
world takes over (:meth:`sim.world.World.reconfigure`: the ``[controller]`` gains and limits,
``[ai]``, the ``[impacts]`` presets, which the impact mocks draw from next), and the HUD
names the tables applied and those that need a restart (the model's: ``[world]``,
``[floor]``, ``[character]``, ``[[objects]]``; the session's own: ``[session]``,
``[[device]]``, ``[coupling]``), which stay as they were. A file that does not read or
validate leaves the last good config in place and the HUD shows the one-line error until it
is fixed. Nothing stops: the session goes on either way.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

from common.configfile import parse_toml_text
from common.errors import UserError
from common.watch import FileWatch
from interact.session_config import SESSION_TABLES, load_session_config, loop_settings
from sim.config import SimConfig
from sim.world import config_changes, live_part

COMMAND = "config"
SHOW_S = 6.0  # s the "reloaded" note stays on the HUD


def config_command(text: str) -> str:
    """The session command that hands a running session the config ``text``."""
    return f"{COMMAND}\n{text}"


def command_text(cmd: str) -> str | None:
    """The config text of a ``config`` command, None for any other command."""
    head, sep, text = cmd.partition("\n")
    return text if sep and head == COMMAND else None


def read_config_text(text: str, origin: str) -> SimConfig:
    """The simulation config of a session config's ``text``, validated as at the start
    (the ``[session]`` table too); a mistake is a one-line :class:`UserError`."""
    cfg, sess, _ = load_session_config(None, text, origin=origin)
    loop_settings(sess)
    return cfg


def _session_tables(text: str, origin: str) -> dict[str, object]:
    root = parse_toml_text(text, origin)
    return {t: root.data.get(t) for t in SESSION_TABLES}


class LiveConfig:
    """The session config file of a live window, read again when it is saved."""

    def __init__(self, cfg: SimConfig, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        src = Path(cfg.source)
        self.path = src if cfg.text and src.is_file() else None  # a recording's: not watched
        self.cfg = cfg  # as the session runs it
        self._session = _session_tables(cfg.text, cfg.source) if self.path else {}
        self.error = ""
        self.note = ""
        self.reloads = 0
        self._note_until = -math.inf
        self._watch = FileWatch(lambda: [self.path] if self.path is not None else [],
                                clock=clock)

    def poll(self) -> str | None:
        """The ``config`` command to send when the file was saved and reads; else None."""
        if self.path is None or not self._watch.changed():
            return None
        origin = str(self.path)
        try:
            text = self.path.read_text(encoding="utf-8")
            new = read_config_text(text, origin)
        except (UserError, OSError, UnicodeDecodeError) as exc:  # ConfigError: a UserError
            self.error = str(exc).splitlines()[0]
            return None
        live, restart = config_changes(self.cfg, new)
        restart += [t for t, v in _session_tables(text, origin).items()
                    if v != self._session[t]]
        self.error = ""
        self.reloads += 1
        parts = [", ".join(f"[{t}]" for t in live) + " applied"] if live else []
        if restart:
            parts.append("not until a restart: " + ", ".join(f"[{t}]" for t in restart))
        self.note = f"config reloaded ({self.path.name}): " + ("; ".join(parts) or
                                                               "nothing changed")
        self._note_until = self.clock() + SHOW_S
        self.cfg = live_part(self.cfg, new)
        return config_command(text)

    def hud(self) -> list[str]:
        """HUD lines: the error, or the last reload's note for a while."""
        if self.error:
            return [f"config NOT reloaded, keeping the last good one: {self.error}"]
        return [self.note] if self.clock() < self._note_until else []
