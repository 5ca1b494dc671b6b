"""Motion patterns: the dominant keyframe animation, runs of states, the lean, grouping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from interact.experiment.patterns import (
    STILL,
    AnimationLabeler,
    Pattern,
    group_patterns,
    pattern_of,
)
from sim.interpolation import PoseSpace
from sim.keyframes import load_keyframe_set


@pytest.fixture(scope="module")
def labeler():
    return AnimationLabeler(PoseSpace(load_keyframe_set()))


def test_the_dominant_animation_is_the_one_whose_keyframes_the_pose_is_at(labeler):
    kset = labeler.kset
    d = {dim.name: i for i, dim in enumerate(kset.dims)}

    def at(**coords):
        q = kset.hub.copy()
        for k, v in coords.items():
            q[d[k]] = v
        return q

    walk, stand = kset.behavior("walk_and_fall"), kset.behavior("stand_up")
    points = [
        (at(), walk, None),
        (at(d_z=0.25), walk, "walk"),
        (at(d_x=0.25), walk, "sidestep"),
        (at(theta_z=math.radians(60), d_z=0.25), walk, "fall_forward"),
        (at(theta_z=math.radians(60), d_z=0.75), walk, "fall_forward_left_foot"),
        (at(theta_z=-math.radians(60), d_z=0.25), walk, "fall_backward"),
        (at(theta_x=math.radians(70)), walk, "fall_left"),
        (at(theta_x=-math.radians(70), d_x=0.5), walk, "fall_right_wide"),
        (at(theta_z=math.radians(60)), stand, "stand_up_front"),
        (at(theta_z=-math.radians(60)), stand, "stand_up_back"),
    ]
    got = labeler(np.stack([p for p, _, _ in points]), np.array([b for _, b, _ in points]))
    names = [None if g == STILL else labeler.names[g] for g in got]
    assert names == [want for _, _, want in points]


def test_a_pattern_is_the_runs_of_states_with_their_animation_and_the_lean():
    fps = 30.0
    t = np.arange(90) / fps
    # standing before the push at 0.5 s; upright stepping, a 2-frame flicker of falling,
    # then falling backward and lying
    state = np.zeros(90, dtype=np.int8)
    state[40:42] = 1
    state[60:75] = 1
    state[75:] = 2
    names = ["walk", "fall_backward"]
    anim = np.full(90, STILL, dtype=np.int8)
    anim[20:60] = 0
    anim[60:] = 1
    anim[50] = 1  # a frame's flicker is no animation run
    theta = np.zeros((90, 3))
    theta[60:, 2] = -np.linspace(0.1, 1.5, 30)  # leaning back, θz < 0
    theta[60:, 0] = -0.1  # a little to the right
    p = pattern_of(t, state, anim, theta, push_time=0.5, fps=fps, names=names)
    assert p.steps == (("upright", "walk"), ("falling", "fall_backward"),
                       ("fallen", "fall_backward"))
    assert p.lean == "back"
    assert p.label == ("upright: walk > falling: fall_backward > fallen: fall_backward; "
                       "lean back")
    still = pattern_of(t, np.zeros(90, np.int8), np.full(90, STILL, np.int8), np.zeros((90, 3)),
                       0.5, fps, names)
    assert still == Pattern((("upright", "still"),), "no lean")


def test_the_strong_push_to_the_chest_falls_backward(small_batch):
    rec = small_batch[0]
    names = [a.name for a in load_keyframe_set().animations]
    p = pattern_of(rec.hidden.t, rec.hidden.state, rec.hidden.animation, rec.hidden.theta,
                   rec.spec.push_time, rec.seen.fps, names)
    assert ("falling", "fall_backward") in p.steps or ("falling",
                                                        "fall_backward_left_foot") in p.steps
    assert p.lean == "back"


def test_patterns_are_grouped_most_frequent_first_with_a_representative():
    a = Pattern((("upright", "walk"),), "back")
    b = Pattern((("upright", "still"),), "no lean")
    groups = group_patterns([b, a, a, b, a], conditions=[7, 3, 5, 7, 5])
    assert [g.pattern for g in groups] == [a, b]
    assert groups[0].members == [1, 2, 4]
    assert groups[0].representative == 2  # the first trial of condition 5, a's commonest
    assert groups[1].representative == 0
