"""The automated observer: a classifier that watches the displayed character and names the
push, scored exactly as paper §6.3 scores people.

It sees only what a viewer sees (:class:`interact.experiment.trials.Seen`: the drawn
skeleton's joint positions at the protocol's frame rate), never the impact, the rigid-body
state, the behaviour or the state machine. Like a viewer it finds its bearings in the first
frame: the character's feet mark the origin, its shoulders and hips its left, so the
features do not depend on where the character stood or which way it faced. It notices the
motion start (the first frame where a joint has moved ``ONSET_M``) and describes the next
``WATCH_S`` seconds at ``SAMPLE_HZ``: where the trunk, head, hands, knees and feet went
(in that first frame's axes) and how the shoulders turned.

One extremely randomised trees classifier (scikit-learn) per parameter is trained on the
trials of the training seeds and tested on the others.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from interact.experiment.design import PARAMETERS, Condition, parameter
from interact.experiment.trials import Seen, TrialRecord

FEATURE_JOINTS = ("pelvis", "chest", "head_end", "hand_l", "hand_r", "knee_l", "knee_r",
                  "toe_l", "toe_r")
ONSET_M = 0.01  # m a joint must move from the first frame for the motion to have begun
WATCH_S = 6.0  # s described after the onset
SAMPLE_HZ = 10.0
TREES = 300


def viewer_axes(first: np.ndarray, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Origin (3,) on the floor between the feet and rows (left, up, front) of the
    character's own axes, from the joints (J, 3) of the first frame."""
    ix = {n: i for i, n in enumerate(names)}
    origin = first[[ix["toe_l"], ix["toe_r"], ix["ankle_l"], ix["ankle_r"]]].mean(axis=0)
    origin[1] = 0.0
    left = (first[ix["shoulder_l"]] - first[ix["shoulder_r"]]
            + first[ix["hip_l"]] - first[ix["hip_r"]])
    left[1] = 0.0
    left /= np.linalg.norm(left)
    up = np.array([0.0, 1.0, 0.0])
    return origin, np.stack([left, up, np.cross(left, up)])


def clip_features(seen: Seen) -> np.ndarray:
    """The feature vector of one watched clip (only its joint positions are read)."""
    joints = np.asarray(seen.joints, dtype=float)
    names = list(seen.joint_names)
    origin, axes = viewer_axes(joints[0], names)
    local = (joints - origin) @ axes.T  # (F, J, 3) in the character's first-frame axes
    moved = np.abs(local - local[0]).max(axis=(1, 2)) > ONSET_M
    onset = int(np.argmax(moved)) if moved.any() else 0
    step = max(1, int(round(seen.fps / SAMPLE_HZ)))
    frames = np.arange(onset, onset + int(round(WATCH_S * seen.fps)) + 1, step)
    frames = np.minimum(frames, len(local) - 1)  # a clip that ended is at rest: hold it
    ix = {n: i for i, n in enumerate(names)}
    watched = local[frames]
    track = watched[:, [ix[n] for n in FEATURE_JOINTS]]
    shoulders = watched[:, ix["shoulder_l"]] - watched[:, ix["shoulder_r"]]
    turn = np.unwrap(np.arctan2(-shoulders[:, 2], shoulders[:, 0]))
    return np.concatenate([track.ravel(), turn])


def features(records: Sequence[TrialRecord]) -> np.ndarray:
    """(trials, features): what the observer gets of each trial, its Seen part only."""
    return np.stack([clip_features(rec.seen) for rec in records])


def truth(conditions: Sequence[Condition]) -> dict[str, np.ndarray]:
    """Each parameter's true value for each trial."""
    return {p.key: np.array([c.value(p.key) for c in conditions]) for p in PARAMETERS}


class Observer:
    """One classifier per parameter, each choosing among that parameter's choices."""

    def __init__(self, seed: int = 0, jobs: int = 1, trees: int = TREES) -> None:
        self.seed = seed
        self.jobs = jobs
        self.trees = trees
        self.models: dict[str, object] = {}

    def fit(self, x: np.ndarray, conditions: Sequence[Condition]) -> Observer:
        from sklearn.ensemble import ExtraTreesClassifier

        for key, values in truth(conditions).items():
            choices = np.asarray(parameter(key).choices)
            labels = np.argmin(np.abs(values[:, None] - choices[None]), axis=1)
            model = ExtraTreesClassifier(n_estimators=self.trees, random_state=self.seed,
                                         n_jobs=self.jobs)
            self.models[key] = model.fit(x, labels)
        return self

    def predict(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Each parameter's chosen value for each trial."""
        return {key: np.asarray(parameter(key).choices)[model.predict(x)]
                for key, model in self.models.items()}


@dataclass
class Score:
    """§6.3's figures for one parameter: accuracy (rate of distance zero), μ and σ of the
    distance normalised by the choices' minimum interval, and the confusion matrix
    (rows: true choice, columns: answered choice)."""

    n: int
    accuracy: float
    mu: float
    sigma: float
    confusion: np.ndarray


def normalised_distance(key: str, answer: np.ndarray, true: np.ndarray) -> np.ndarray:
    """(answer - truth) / the parameter's minimum interval of choices: signed, so μ shows a
    bias (§6.3)."""
    return (np.asarray(answer, float) - np.asarray(true, float)) / parameter(key).interval


def score(true: Mapping[str, np.ndarray], answer: Mapping[str, np.ndarray]) -> dict[str, Score]:
    """Per parameter: accuracy, μ, σ (the sample standard deviation) and confusion."""
    out = {}
    for p in PARAMETERS:
        t, a = np.asarray(true[p.key], float), np.asarray(answer[p.key], float)
        d = normalised_distance(p.key, a, t)
        choices = np.asarray(p.choices)
        ti = _choice_index(choices, t, p.key)
        ai = _choice_index(choices, a, p.key)
        confusion = np.zeros((len(choices), len(choices)), dtype=np.int64)
        np.add.at(confusion, (ti, ai), 1)
        out[p.key] = Score(
            n=len(d),
            accuracy=float(np.mean(np.isclose(d, 0.0))) if len(d) else float("nan"),
            mu=float(np.mean(d)) if len(d) else float("nan"),
            sigma=float(np.std(d, ddof=1)) if len(d) > 1 else float("nan"),
            confusion=confusion,
        )
    return out


def _choice_index(choices: np.ndarray, values: np.ndarray, key: str) -> np.ndarray:
    idx = np.argmin(np.abs(values[:, None] - choices[None]), axis=1)
    off = ~np.isclose(choices[idx], values)
    if off.any():
        raise ValueError(f"{key}: {values[off][0]:g} is not one of the choices "
                         f"{', '.join(f'{c:g}' for c in choices)}")
    return idx
