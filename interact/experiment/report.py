"""The experiment's outputs: Table 1 as §6.3 reports it (beside the paper's human figures),
confusion matrices, the conditions that are confused and how their motions compare, the
motion patterns, participants' answers merged; as text, CSV, PNG, Markdown and JSON."""

from __future__ import annotations

import csv
import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.errors import UserError
from interact.experiment.design import (
    FORCES,
    PAPER_TABLE1,
    PARAMETER_KEYS,
    PARAMETERS,
    Condition,
    figure9_grid,
    parameter,
)
from interact.experiment.observer import Score, score, truth, viewer_axes
from interact.experiment.trials import Seen
from sim.keyframes import resolve_set

TABLE_COLUMNS = ["source", "parameter", "n", "accuracy", "mu", "sigma"]
STUDY_COLUMNS = ["participant", "trial", "seed", "condition", "pos", "dir", "h", "force",
                 "answer_pos", "answer_dir", "answer_h", "answer_force", "replays",
                 "response_s"]
FELL_HEAD_M = 0.7  # the head this low: the character is down


# ------------------------------------------------------------------ Table 1
@dataclass
class Row:
    """One source's Table 1 figures (paper, observer, people)."""

    source: str
    figures: dict[str, dict[str, float]]  # "accuracy"/"mu"/"sigma" -> parameter -> value
    n: int | None = None


def paper_row() -> Row:
    return Row("paper (6 people x 20 trials)", {k: dict(v) for k, v in PAPER_TABLE1.items()},
               120)


def scores_row(source: str, scores: Mapping[str, Score]) -> Row:
    figures = {m: {k: getattr(scores[k], m) for k in PARAMETER_KEYS}
               for m in ("accuracy", "mu", "sigma")}
    return Row(source, figures, scores[PARAMETER_KEYS[0]].n)


def table_text(rows: Sequence[Row]) -> list[str]:
    """Table 1 as aligned text, one block per figure, the sources side by side."""
    heads = [p.title for p in PARAMETERS]
    width = max(len(r.source) for r in rows) + 2
    out = [" " * (width + 10) + "".join(f"{h:>11}" for h in heads)]
    for metric, name in (("accuracy", "accuracy"), ("mu", "mu"), ("sigma", "sigma")):
        for r in rows:
            vals = "".join(f"{_num(r.figures[metric][k]):>11}" for k in PARAMETER_KEYS)
            out.append(f"{name:<10}{r.source:<{width}}{vals}")
    return out


def table_markdown(rows: Sequence[Row]) -> list[str]:
    out = ["| figure | source | " + " | ".join(_md(p.title) for p in PARAMETERS) + " |",
           "| --- | --- |" + " ---: |" * len(PARAMETERS)]
    for metric, name in (("accuracy", "accuracy"), ("mu", "μ"), ("sigma", "σ")):
        for r in rows:
            out.append(f"| {name} | {r.source} | "
                       + " | ".join(_num(r.figures[metric][k]) for k in PARAMETER_KEYS) + " |")
    return out


def _md(text: str) -> str:
    """Text for a Markdown table cell (``|F|`` would end the cell)."""
    return text.replace("|", "\\|")


def _num(x: float) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3f}"


def write_table_csv(path: Path, rows: Sequence[Row]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TABLE_COLUMNS)
        for r in rows:
            for k in PARAMETER_KEYS:
                w.writerow([r.source, k, "" if r.n is None else r.n]
                           + [f"{r.figures[m][k]:.6g}" for m in ("accuracy", "mu", "sigma")])


def read_table_csv(path: Path) -> list[Row]:
    rows: dict[str, Row] = {}
    for rec in read_csv_rows(path, TABLE_COLUMNS):
        try:
            row = rows.setdefault(rec["source"], Row(rec["source"], {m: {} for m in
                                                                     ("accuracy", "mu",
                                                                      "sigma")}))
            row.n = int(rec["n"]) if rec["n"] else None
            for m in ("accuracy", "mu", "sigma"):
                row.figures[m][rec["parameter"]] = float(rec[m])
        except ValueError as exc:
            raise UserError(f"{path}: line {rec['_line']}: {exc}") from None
    for r in rows.values():
        missing = [k for k in PARAMETER_KEYS if k not in r.figures["accuracy"]]
        if missing:
            raise UserError(f"{path}: source {r.source!r} has no row for {missing[0]}")
    return list(rows.values())


def confusion_markdown(key: str, s: Score) -> list[str]:
    names = parameter(key).names()
    out = ["| true \\ answered | " + " | ".join(names) + " | accuracy |",
           "| --- |" + " ---: |" * (len(names) + 1)]
    for i, name in enumerate(names):
        row = s.confusion[i]
        total = row.sum()
        cells = [f"**{v}**" if j == i else (str(v) if v else "·") for j, v in enumerate(row)]
        acc = f"{row[i] / total:.2f}" if total else "–"
        out.append(f"| {name} | " + " | ".join(cells) + f" | {acc} |")
    return out


def write_confusion_csv(path: Path, key: str, s: Score) -> None:
    names = parameter(key).names()
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["true \\ answered"] + names)
        for i, name in enumerate(names):
            w.writerow([name] + s.confusion[i].tolist())


def plot_table(path: Path, rows: Sequence[Row], confusions: Mapping[str, Score] | None,
               title: str = "") -> None:
    """Accuracy per parameter for every source, and the confusion matrices of ``title``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if confusions is None:
        fig, ax = plt.subplots(figsize=(6, 4.2))
        axes = [ax]
    else:
        fig, axes = plt.subplots(1, 5, figsize=(19, 4.2),
                                 gridspec_kw={"width_ratios": [1.6, 1, 1.3, 1, 0.8]})
    ax = axes[0]
    width = 0.8 / len(rows)
    x = np.arange(len(PARAMETERS))
    for k, r in enumerate(rows):
        ax.bar(x + (k - (len(rows) - 1) / 2) * width,
               [r.figures["accuracy"][p] for p in PARAMETER_KEYS], width, label=r.source)
    ax.set_xticks(x, [p.title for p in PARAMETERS])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("accuracy (rate of distance 0)")
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title("Table 1: accuracy")
    for ax, p in zip(axes[1:], PARAMETERS if confusions is not None else (), strict=True):
        m = confusions[p.key].confusion
        frac = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
        ax.imshow(frac, cmap="Blues", vmin=0, vmax=1)
        names = p.names()
        ax.set_xticks(range(len(names)), names, fontsize=7, rotation=45)
        ax.set_yticks(range(len(names)), names, fontsize=7)
        for i in range(len(names)):
            for j in range(len(names)):
                if m[i, j]:
                    ax.text(j, i, str(m[i, j]), ha="center", va="center", fontsize=7,
                            color="white" if frac[i, j] > 0.5 else "black")
        ax.set_title(f"{title}: {p.title}", fontsize=9)
        ax.set_xlabel("answered", fontsize=8)
        ax.set_ylabel("true", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------ why conditions are confused
def describe(seen: Seen) -> dict[str, float]:
    """What a viewer would say of a trial, from its displayed joints: how far and which way
    the feet ended up (m, degrees counter-clockwise from the character's front), how far
    it turned (degrees), its largest lean of the trunk (degrees) and whether it went down."""
    j = np.asarray(seen.joints, float)
    names = list(seen.joint_names)
    ix = {n: i for i, n in enumerate(names)}
    origin, axes = viewer_axes(j[0], names)
    local = (j - origin) @ axes.T
    feet = local[-1, [ix["toe_l"], ix["toe_r"], ix["ankle_l"], ix["ankle_r"]]].mean(axis=0)
    sh = local[:, ix["shoulder_l"]] - local[:, ix["shoulder_r"]]
    turn = np.unwrap(np.arctan2(-sh[:, 2], sh[:, 0]))
    trunk = local[:, ix["head_end"]] - local[:, ix["pelvis"]]
    lean = np.degrees(np.arccos(np.clip(trunk[:, 1] / np.linalg.norm(trunk, axis=1), -1, 1)))
    return {"step_x": float(feet[0]), "step_z": float(feet[2]),
            "turn": float(np.degrees(turn[-1] - turn[0])), "lean": float(lean.max()),
            "fell": float(local[:, ix["head_end"], 1].min() < FELL_HEAD_M)}


def motion_words(d: Mapping[str, float]) -> str:
    from interact.experiment.patterns import SECTORS

    dist = math.hypot(d["step_x"], d["step_z"])
    heading = math.atan2(d["step_x"], d["step_z"])  # counter-clockwise from the front
    way = SECTORS[int(round(heading / (math.pi / 4))) % 8]
    fell = f", down in {d['fell']:.0%}" if d["fell"] > 0 else ""
    return (f"feet {dist:.2f} m {way} ({math.degrees(heading):+.0f}°), turns "
            f"{d['turn']:+.0f}°, leans {d['lean']:.0f}°{fell}")


def nominal_push(cfg, c: Condition) -> tuple[np.ndarray, np.ndarray]:
    """Where a condition's push lands (S_r) and its force (S_c), without the nuisance."""
    from sim.impacts import Impact, impact_geometry

    imp = Impact(0.0, cfg.impacts.magnitude(c.force), cfg.impacts.duration, c.h, c.pos, c.dir)
    return impact_geometry(cfg.character, imp)


def same_push(cfg, a: Condition, b: Condition) -> bool:
    """Whether two conditions push the same point with the same force: then no viewer, and
    no observer, can tell them apart."""
    (pa, fa), (pb, fb) = nominal_push(cfg, a), nominal_push(cfg, b)
    return bool(np.allclose(pa, pb, atol=1e-6) and np.allclose(fa, fb, atol=1e-6))


def impulse_words(cfg, c: Condition) -> str:
    """The push's nominal angular impulse about the centre of mass (upright body): the
    part that turns it (about the vertical) and the part that tips it."""
    point, f = nominal_push(cfg, c)
    ang = np.cross(point, f) * cfg.impacts.duration
    return f"turn {ang[1]:+.1f}, tip {math.hypot(ang[0], ang[2]):.1f} N m s"


@dataclass
class Confusion:
    true: Condition
    taken_for: str  # the predicted condition's label (or the wrong values)
    count: int
    of: int
    wrong: list[str]  # parameter titles answered wrongly


def _taken_for(conditions: Sequence[Condition], predicted: Mapping[str, np.ndarray]
               ) -> list[Condition | None]:
    """The grid condition each trial's four answers name (None: no such cell, e.g. a
    θdir+θpos that no θdir reaches from the answered θpos)."""
    grid = {(c.pos, c.pos + c.dir, c.h, c.force): c for c in figure9_grid()}
    return [grid.get((predicted["pos"][i], predicted["dir_plus_pos"][i], predicted["h"][i],
                      FORCES[int(predicted["force"][i])])) for i in range(len(conditions))]


def confusions(conditions: Sequence[Condition], predicted: Mapping[str, np.ndarray],
               top: int = 12) -> list[Confusion]:
    """The most frequent (true condition -> what it was taken for) mistakes."""
    true = truth(conditions)
    per_condition = Counter(c.label for c in conditions)
    taken = _taken_for(conditions, predicted)
    mistakes: Counter = Counter()
    wrong_of: dict = {}
    for i, c in enumerate(conditions):
        wrong = [p.title for p in PARAMETERS if not np.isclose(predicted[p.key][i],
                                                               true[p.key][i])]
        if not wrong:
            continue
        label = taken[i].label if taken[i] is not None else (
            f"pos={predicted['pos'][i]:+.0f} dir+pos={predicted['dir_plus_pos'][i]:+.0f} "
            f"h={predicted['h'][i]:.1f} {FORCES[int(predicted['force'][i])]} (not in the grid)")
        mistakes[(c, label)] += 1
        wrong_of[(c, label)] = wrong
    return [Confusion(c, label, n, per_condition[c.label], wrong_of[(c, label)])
            for (c, label), n in mistakes.most_common(top)]


def findings(cfg, conditions: Sequence[Condition], predicted: Mapping[str, np.ndarray]
             ) -> list[str]:
    """Where each parameter's errors concentrate (a factor level holding over half of them
    and at least 1.5 times its share of the trials), and how many were between conditions
    whose pushes are the very same."""
    true = truth(conditions)
    taken = _taken_for(conditions, predicted)
    out = []
    factors = (("h", lambda c: f"h={c.h:.1f}"), ("force", lambda c: c.force),
               ("pos", lambda c: f"pos={c.pos:+.0f}"), ("dir", lambda c: f"dir={c.dir:+.0f}"))
    for p in PARAMETERS:
        wrong = [c for i, c in enumerate(conditions)
                 if not np.isclose(predicted[p.key][i], true[p.key][i])]
        if not wrong:
            out.append(f"{p.title}: no errors.")
            continue
        notes = []
        for name, level in factors:
            if name == p.key:
                continue
            lvl, n = Counter(level(c) for c in wrong).most_common(1)[0]
            share_all = sum(level(c) == lvl for c in conditions) / len(conditions)
            if n / len(wrong) > 0.5 and n / len(wrong) >= 1.5 * share_all:
                notes.append(f"{n / len(wrong):.0%} at {lvl} (which is {share_all:.0%} of "
                             "the trials)")
        same = sum(1 for i, c in enumerate(conditions)
                   if not np.isclose(predicted[p.key][i], true[p.key][i])
                   and taken[i] is not None and same_push(cfg, c, taken[i]))
        if same:
            notes.append(f"{same} between conditions that push the same point with the "
                         "same force")
        where = "; ".join(notes) if notes else "spread over the grid"
        out.append(f"{p.title}: {len(wrong)} of {len(conditions)} wrong — {where}.")
    return out


# ------------------------------------------------------------------ participants
def read_answers(paths: Iterable[Path]) -> list[dict[str, str]]:
    rows = []
    for p in paths:
        rows += read_csv_rows(p, STUDY_COLUMNS)
    return rows


def answer_scores(rows: Sequence[Mapping[str, str]]) -> dict[str, Score]:
    """Table 1 figures of participants' answers (θdir+θpos from their θpos and θdir)."""
    true: dict[str, list[float]] = {k: [] for k in PARAMETER_KEYS}
    ans: dict[str, list[float]] = {k: [] for k in PARAMETER_KEYS}
    for r in rows:
        try:
            for out, prefix in ((true, ""), (ans, "answer_")):
                pos, d = float(r[prefix + "pos"]), float(r[prefix + "dir"])
                out["pos"].append(pos)
                out["dir_plus_pos"].append(pos + d)
                out["h"].append(float(r[prefix + "h"]))
                force = r[prefix + "force"]
                if force not in FORCES:
                    raise ValueError(f"force {force!r} is not weak or strong")
                out["force"].append(float(FORCES.index(force)))
        except ValueError as exc:
            raise UserError(f"{r['_file']}: line {r['_line']}: {exc}") from None
    try:
        return score({k: np.array(v) for k, v in true.items()},
                     {k: np.array(v) for k, v in ans.items()})
    except ValueError as exc:
        raise UserError(f"participants' answers: {exc}") from None


def study_files(paths: Iterable[str]) -> tuple[list[Path], list[Path]]:
    """The participants' CSVs and the observer's table.csv files under ``paths`` (files or
    folders, searched recursively)."""
    answers, tables = [], []
    for name in paths:
        p = Path(name)
        if not p.exists():
            raise UserError(f"{p}: no such file or folder")
        files = [p] if p.is_file() else sorted(p.rglob("*.csv"))
        for f in files:
            if f.name.startswith("merged_"):  # an earlier `experiment report`'s own output
                continue
            head = _header(f)
            if head == STUDY_COLUMNS:
                answers.append(f)
            elif head == TABLE_COLUMNS:
                tables.append(f)
    return answers, tables


def _header(path: Path) -> list[str] | None:
    try:
        with path.open(newline="") as f:
            return next(csv.reader(f), None)
    except (OSError, UnicodeDecodeError):
        return None


def read_csv_rows(path: Path, columns: list[str]) -> list[dict[str, str]]:
    try:
        with path.open(newline="") as f:
            reader = csv.reader(f)
            head = next(reader, None)
            if head != columns:
                raise UserError(f"{path}: expected the columns {','.join(columns)}")
            out = []
            for line, row in enumerate(reader, start=2):
                if not row:
                    continue
                if len(row) != len(columns):
                    raise UserError(f"{path}: line {line}: {len(row)} fields, expected "
                                    f"{len(columns)}")
                rec = dict(zip(columns, row, strict=True))
                rec["_line"], rec["_file"] = str(line), str(path)
                out.append(rec)
            return out
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text CSV file") from None


# ------------------------------------------------------------------ impacts outputs
def impacts_json(result) -> dict:
    """The one object ``interact experiment impacts --json`` prints."""
    s = result.scores
    return {
        "conditions": len(result.conditions),
        "trials": len(result.records),
        "accuracy": {k: round(s[k].accuracy, 4) for k in PARAMETER_KEYS},
        "mu": {k: round(s[k].mu, 4) for k in PARAMETER_KEYS},
        "sigma": {k: round(s[k].sigma, 4) for k in PARAMETER_KEYS},
        "patterns": len(result.groups),
        "paper": {"accuracy": dict(PAPER_TABLE1["accuracy"])},
    }


def impacts_rows(result) -> list[Row]:
    return [paper_row(), scores_row("observer (test trials)", result.scores)]


def write_impacts(result, out: Path, sheet: bool = True) -> list[Path]:
    """Everything ``--out DIR`` gets; returns the files written."""
    from interact.experiment.sheet import contact_sheet

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot create: {exc.strerror}") from None
    written = []
    rows = impacts_rows(result)
    number = {g.pattern: k + 1 for k, g in enumerate(result.groups)}
    path = out / "trials.csv"
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["split", "seed", "condition", "pos", "dir", "h", "force", "push_time_s",
                    "heading_deg", "offset_x_m", "offset_z_m", "force_n", "pos_deg",
                    "dir_deg", "h_m", "frames", "rest_after_s", "pattern"])
        for rec, pat in zip(result.records, result.patterns, strict=True):
            s, c = rec.spec, rec.spec.condition
            split = "train" if s.seed in result.train_seeds else "test"
            rest = "" if rec.rest_after is None else f"{rec.rest_after:.3f}"
            w.writerow([split, s.seed, s.index, f"{c.pos:g}", f"{c.dir:g}", f"{c.h:g}",
                        c.force, f"{s.push_time:.4f}", f"{math.degrees(s.heading):.2f}",
                        f"{s.offset[0]:.4f}", f"{s.offset[1]:.4f}", f"{s.force:.2f}",
                        f"{s.pos:.3f}", f"{s.dir:.3f}", f"{s.h:.4f}", len(rec.seen.joints),
                        rest, number[pat]])
    written.append(path)
    path = out / "observer.csv"
    true = result.truth
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["seed", "condition", "label"] + [f"{p}_{k}" for k in PARAMETER_KEYS
                                                     for p in ("true", "answer")])
        for i, rec in enumerate(result.test):
            w.writerow([rec.spec.seed, rec.spec.index, rec.spec.condition.label]
                       + [f"{d[k][i]:g}" for k in PARAMETER_KEYS
                          for d in (true, result.predicted)])
    written.append(path)
    write_table_csv(out / "table.csv", rows)
    written.append(out / "table.csv")
    for k in PARAMETER_KEYS:
        write_confusion_csv(out / f"confusion_{k}.csv", k, result.scores[k])
        written.append(out / f"confusion_{k}.csv")
    plot_table(out / "table.png", rows, result.scores, "observer")
    written.append(out / "table.png")
    path = out / "patterns.csv"
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["pattern", "trials", "conditions", "shown_seed", "shown_condition",
                    "description"])
        for k, g in enumerate(result.groups):
            rep = result.records[g.representative].spec
            conds = len({result.records[i].spec.index for i in g.members})
            w.writerow([k + 1, len(g.members), conds, rep.seed, rep.condition.label,
                        g.pattern.label])
    written.append(path)
    if sheet:
        groups = [(g.pattern.label, len(g.members), result.records[g.representative])
                  for g in result.groups]
        written.append(contact_sheet(groups, out / "patterns.png"))
    path = out / "report.md"
    path.write_text("\n".join(impacts_markdown(result, rows, sheet)) + "\n", encoding="utf-8")
    written.append(path)
    return written


def impacts_markdown(result, rows: Sequence[Row], sheet: bool = True) -> list[str]:
    proto = result.protocol
    n, tr = proto.nuisance, proto.trials
    n_cond = len(result.conditions)
    commit = _commit()
    out = [
        "# Impact estimation (paper §6.2–6.3): the automated observer",
        "",
        f"{len(result.records)} trials: {n_cond} conditions × {len(result.train_seeds)} seeds "
        f"for training (seeds {_span(result.train_seeds)}) and as many for testing (seeds "
        f"{_span(result.test_seeds)}); physics {result.cfg.source}, keyframes "
        f"{resolve_set(result.keyframes)}"
        + (f", code {commit}" if commit else "") + ".",
        "",
        f"Nuisance model ({proto.source}): push at a uniform instant in "
        f"{n.push_time[0]:g}–{n.push_time[1]:g} s, heading uniform within "
        f"±{n.heading_deg:g}°, start position within ±{n.position:g} m, |F| × "
        f"(1 ± {n.force_jitter:g}), θpos and θdir ± {n.angle_jitter_deg:g}°, "
        f"h ± {n.height_jitter:g} m; watched at {tr.fps:g} fps until at rest for "
        f"{tr.rest_hold:g} s or {tr.window:g} s after the push.",
        "",
        "## Table 1",
        "",
        "Accuracy is the rate of answers at distance 0; μ and σ are the mean and (sample) "
        "standard deviation of the signed distance (answer − truth) divided by the minimum "
        "interval of the choices (45°, 45°, 0.5 m, weak→strong = 1).",
        "",
        *table_markdown(rows),
        "",
        "## What is confused",
        "",
        *[f"- {line}" for line in findings(result.cfg, [r.spec.condition for r in result.test],
                                           result.predicted)],
        "",
    ]
    for p in PARAMETERS:
        out += [f"### {_md(p.title)}", "", *confusion_markdown(p.key, result.scores[p.key]),
                ""]
    mistakes = confusions([r.spec.condition for r in result.test], result.predicted)
    if mistakes:
        seen = _condition_descriptions(result.records)
        out += ["### Conditions taken for others",
                "",
                "What a viewer sees of each (means over its trials, from the displayed joints: "
                "where the feet end up, the turn, the largest lean, how often it goes down) "
                "and the push's nominal angular impulse about the centre of mass. Where both "
                "columns match, the physics and the poses make the two conditions look alike.",
                "",
                "| condition | taken for | times | wrong | it looks like | the other looks like"
                " | its push | the other's push |",
                "| --- | --- | ---: | --- | --- | --- | --- | --- |"]
        by_label = {c.label: c for c in figure9_grid()}
        for m in mistakes:
            other = by_label.get(m.taken_for)
            out.append(
                f"| {m.true.label} | {m.taken_for} | {m.count} of {m.of} | "
                f"{_md(', '.join(m.wrong))}"
                f" | {seen.get(m.true.label, '–')} | "
                f"{seen.get(m.taken_for, '–') if other else '–'} | "
                f"{impulse_words(result.cfg, m.true)} | "
                + (("**the same push**" if same_push(result.cfg, m.true, other)
                    else impulse_words(result.cfg, other)) if other else "–") + " |")
        out.append("")
    total = len(result.records)
    out += ["## Motion patterns", "",
            f"{len(result.groups)} distinct patterns over {total} trials (the paper: about 30). "
            "A pattern is the sequence of controller states after the push, each with the "
            "keyframe animation that dominates the pose blend, plus the direction of the "
            "largest lean (interact/experiment/patterns.py)."
            + (" One representative of each: [patterns.png](patterns.png)." if sheet else ""),
            "",
            "| # | trials | conditions | pattern |", "| ---: | ---: | ---: | --- |"]
    for k, g in enumerate(result.groups):
        conds = len({result.records[i].spec.index for i in g.members})
        out.append(f"| {k + 1} | {len(g.members)} | {conds} | {g.pattern.label} |")
    return out


def _condition_descriptions(records) -> dict[str, str]:
    by: dict[str, list[dict[str, float]]] = {}
    for rec in records:
        by.setdefault(rec.spec.condition.label, []).append(describe(rec.seen))
    return {label: motion_words({k: float(np.mean([d[k] for d in ds])) for k in ds[0]})
            for label, ds in by.items()}


def _span(seeds: Sequence[int]) -> str:
    return f"{seeds[0]}–{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])


def _commit() -> str | None:
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


# ------------------------------------------------------------------ merged report
def merged_json(rows: Sequence[Row]) -> dict:
    """``experiment report --json``: every source's Table 1 figures."""
    return {"sources": [{"source": r.source, "trials": r.n,
                         **{m: {k: round(r.figures[m][k], 4) for k in PARAMETER_KEYS}
                            for m in ("accuracy", "mu", "sigma")}} for r in rows],
            "paper": {"accuracy": dict(PAPER_TABLE1["accuracy"])}}


def write_merged(out: Path, rows: Sequence[Row], people: Mapping[str, Score] | None,
                 answers: Sequence[Path], tables: Sequence[Path]) -> list[Path]:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot create: {exc.strerror}") from None
    write_table_csv(out / "merged_table.csv", rows)
    plot_table(out / "merged_table.png", rows, people, "people")
    lines = ["# Impact estimation (paper §6.3): people, observer and paper", "",
             f"Participants' answers: {', '.join(str(a) for a in answers) or 'none'}; "
             f"observer tables: {', '.join(str(t) for t in tables) or 'none'}.", "",
             *table_markdown(rows), ""]
    if people is not None:
        lines += ["## People's confusion matrices", ""]
        for p in PARAMETERS:
            lines += [f"### {_md(p.title)}", "", *confusion_markdown(p.key, people[p.key]), ""]
    path = out / "merged_report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return [out / "merged_table.csv", out / "merged_table.png", path]
