"""The Figure 9 impact presets, ``[impacts]`` of a simulation config: what ``weak`` and
``strong`` mean for the simulation's ``--impact`` and for the mock impact devices alike
(devices may not import sim, so the one declaration lives here)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from common.configfile import CONFIG_DIR, load_toml
from common.settings import read_settings, setting

NAMES = ("weak", "strong")


@dataclass(frozen=True)
class ImpactPresets:
    # the paper gives no numbers: |F| of its two strengths, applied for `duration`
    weak: float = setting(300.0, min=0.0, unit="N", doc="force of a weak impact")
    strong: float = setting(600.0, min=0.0, unit="N", doc="force of a strong impact")
    duration: float = setting(0.1, min=0.0, min_exclusive=True, unit="s",
                              doc="how long an impact's force is applied")

    def magnitude(self, name: str) -> float:
        """The force (N) of a preset named ``weak`` or ``strong``."""
        if name not in NAMES:
            raise KeyError(name)
        return getattr(self, name)


def read_impact_presets(path: str | Path | None = None) -> ImpactPresets:
    """``[impacts]`` of a config file (the shipped configs/paper.toml by default)."""
    return read_settings(ImpactPresets, load_toml(path or CONFIG_DIR / "paper.toml")
                         .table("impacts"))
