"""Extra rigid bodies declared in the config: they exist, fall, rest, and get pushed."""

from __future__ import annotations

import numpy as np
import pytest

from common.configfile import parse_toml_text
from common.errors import ConfigError
from sim.config import config_from_section
from sim.impacts import Impact
from sim.world import World

OBJECTS = """
[[objects]]
name = "box"
shape = "box"
size = [0.2, 0.2, 0.2]
mass = 8.0
position = [0.0, 0.2, -0.45]

[[objects]]
name = "ball"
shape = "sphere"
size = [0.1]
mass = 1.0
position = [3.0, 1.0, 0.0]
"""


def test_objects_fall_rest_and_are_pushed_by_a_character():
    cfg = config_from_section(parse_toml_text(OBJECTS, "objects"))
    world = World(cfg, 1)
    # The character, pushed straight back, steps into the box behind it.
    world.schedule_impact(Impact(0.2, cfg.impacts.strong, 0.1, 1.0, 0.0, 0.0))
    pos0, _ = world.object_poses()
    world.run(3.0)
    pos, quat = world.object_poses()
    assert pos.shape == (2, 3) and quat.shape == (2, 4)
    assert pos[1, 1] == pytest.approx(0.1, abs=0.01)  # the ball fell and lies on the floor
    assert np.hypot(*(pos[1] - pos0[1])[[0, 2]]) < 0.05
    assert pos[0, 2] < pos0[0, 2] - 0.05  # the box was shoved back (-z)


def test_a_bad_object_is_one_clear_error():
    bad = OBJECTS.replace('shape = "sphere"', 'shape = "cone"')
    with pytest.raises(ConfigError, match=r"\[objects\[1\]\] shape = 'cone': must be one of"):
        config_from_section(parse_toml_text(bad, "objects"))


@pytest.mark.parametrize("name", ['x" pos="0 9 0', "a b", "1box", "", "x" * 65, "bäll"])
def test_an_object_name_that_is_not_an_identifier_is_refused(name):
    """Issue 12: a name with ``"`` was pasted into the MJCF and could inject bodies."""
    bad = OBJECTS.replace('name = "ball"', f"name = '{name}'")  # a TOML literal string
    with pytest.raises(ConfigError, match=r"\[objects\[1\]\] name = .*: must be 1 to 64 letters"):
        config_from_section(parse_toml_text(bad, "objects"))


def test_the_mjcf_is_built_as_xml_so_values_are_never_markup():
    """The world's MJCF comes from an element tree: one body per object, named as given."""
    import xml.etree.ElementTree as ET

    from sim.model import build_mjcf

    cfg = config_from_section(parse_toml_text(OBJECTS, "objects"))
    root = ET.fromstring(build_mjcf(cfg, 2))
    names = [b.get("name") for b in root.iter("body")]
    assert names == ["char0", "char1", "obj_box", "obj_ball"]
