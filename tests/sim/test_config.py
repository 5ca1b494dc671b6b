"""The simulation config: each setting declared once in sim/config.py, the shipped
configs/paper.toml listing every one of them with the declared default, and bad values
refused with a line that names the file, the table and the key."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from common.configfile import CONFIG_DIR, load_toml, parse_toml_text
from common.errors import ConfigError
from common.settings import file_keys, settings_of
from sim.config import TABLES, ControllerConfig, config_from_section, load_sim_config
from sim.coupling import CouplingConfig, coupling_config, load_coupling_config


def test_the_declared_defaults_are_those_of_configs_paper_toml():
    shipped = load_sim_config()
    built_in = config_from_section(parse_toml_text("", "(empty)"))
    assert replace(built_in, source="", text="") == replace(shipped, source="", text="")
    root = load_toml(CONFIG_DIR / "paper.toml")
    for name, cls in TABLES.items():  # the file documents every setting
        assert set(root.data[name]) == set(file_keys(cls)), name


def test_the_declared_coupling_is_that_of_configs_coupling_toml():
    assert load_coupling_config() == CouplingConfig()
    table = load_toml(CONFIG_DIR / "coupling.toml").data["coupling"]
    assert set(table) == set(file_keys(CouplingConfig))


def test_every_setting_says_its_range_or_meaning():
    for cls in (*TABLES.values(), CouplingConfig):
        for name, hint, s in settings_of(cls):
            assert hint is bool or s.min is not None or s.doc, f"{cls.__name__}.{name}"


def test_a_partial_file_keeps_the_other_defaults_and_reads_degrees():
    cfg = config_from_section(parse_toml_text(
        "[controller]\nlying_kd = 10.0\nfall_tilt_deg = 30\n", "my.toml"))
    assert cfg.controller == replace(ControllerConfig(), lying_kd=10.0,
                                     fall_tilt=math.radians(30.0))


@pytest.mark.parametrize("text, message", [
    ("[controller]\nfall_tilt_deg = 95.0\n", "my.toml: [controller] fall_tilt_deg = 95.0: "
                                              "must be <= 89"),
    ("[controller]\nrecover_tilt_deg = 30.0\n", "[controller] recover_tilt_deg = 30.0: must "
                                                 "be below fall_tilt_deg"),
    ("[character]\ncom_height = 2.0\n", "[character] com_height = 2.0: must be below the "
                                         "height (1.5 m)"),
    ("[character]\ninertia = [1.0, 2.0]\n", "[character] inertia = [1.0, 2.0]: must be a list "
                                             "of 3 finite numbers"),
    ("[world]\nfloor = 'yes'\n", "[world] floor = 'yes': must be true or false"),
    ("[world]\ndt = 'fast'\n", "[world] dt = 'fast': must be a number"),
    ("[ai]\nwalk_sped = 1.0\n", "[ai] walk_sped: unknown key"),
    ("[impacts]\nduration = 0.0\n", "[impacts] duration = 0.0: must be > 0"),
    ("[controller]\nq_tilt = 400.0\n", "[controller] q_tilt = 400.0: retired with the LQR "
                                         "controller: remove it"),
])
def test_bad_values_name_the_file_table_and_key(text, message):
    with pytest.raises(ConfigError) as e:
        config_from_section(parse_toml_text(text, "my.toml"))
    assert message in str(e.value)


def test_a_coupling_table_over_a_base():
    base = CouplingConfig(stiffness=100.0)
    got = coupling_config(parse_toml_text("scale = 2.0\n", "t.toml"), base)
    assert got == replace(base, scale=2.0)
    with pytest.raises(ConfigError, match=r"proxy_mass = 0.0: must be > 0"):
        coupling_config(parse_toml_text("proxy_mass = 0.0\n", "t.toml"))
