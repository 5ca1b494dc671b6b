"""``weak`` and ``strong`` from a mock device mean the session config's ``[impacts]``."""

from __future__ import annotations

import re

import numpy as np

from common.configfile import CONFIG_DIR
from interact.cli import main
from interact.recorder import read_recording


def test_mock_impacts_use_the_session_configs_presets(tmp_path):
    cfg = tmp_path / "my.toml"
    shipped = (CONFIG_DIR / "paper.toml").read_text()
    cfg.write_text(re.sub(r"(?m)^strong = .*$", "strong = 50.0", shipped))
    rec = tmp_path / "s.mcap"
    assert main(["run", "--config", str(cfg), "--sim-clock", "--headless", "--quiet",
                 "--duration", "0.6", "--device", "mock://impacts?t=0.2&magnitude=strong",
                 "--record", str(rec)]) == 0
    forces = [np.linalg.norm(r["force"]) for m in read_recording(rec).topic("/forces/applied")
              for r in m["routes"]]
    assert forces and max(forces) == 50.0
