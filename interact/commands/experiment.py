"""``interact experiment impacts|study|report``: the paper's evaluation (§6.2, §6.3)."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from common.errors import UserError
from interact.commands.keyframes import add_keyframes_option


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("experiment", help="the paper's impact-estimation experiment (§6): "
                                          "observer, patterns, participant study",
                       description=__doc__.splitlines()[0])
    verbs = p.add_subparsers(dest="verb", metavar="VERB", parser_class=type(p))
    p.set_defaults(func=lambda args: p.print_help() or 2)

    i = verbs.add_parser(
        "impacts", help="run Figure 9's conditions, score the automated observer as Table 1",
        description=(
            "Run every Figure 9 condition (θpos, θdir in -45, 0, 45 deg; h in 0, 0.5, 1 m; "
            "|F| weak or strong) N times for training and N times for testing, on characters "
            "placed and pushed as the nuisance model draws (configs/experiment.toml), many to "
            "a world and the worlds over K processes. An automated observer (scikit-learn) "
            "that sees only the displayed skeleton learns from the training seeds and "
            "answers for the test seeds; its Table 1 is printed beside the paper's, with the "
            "number of distinct motion patterns."))
    _common(i)
    add_keyframes_option(i, help="keyframe set the characters are posed by, which the "
                         "observer sees (FILE or a shipped set's name, e.g. cartoon; default: "
                         "configs/keyframes/paper.toml)")
    i.add_argument("--trials", type=int, default=5, metavar="N",
                   help="trials per condition for training, and as many for testing "
                        "(default 5: 540 trials)")
    i.add_argument("--seed", type=int, default=0, metavar="S",
                   help="first seed: training uses S..S+N-1, testing the next N")
    i.add_argument("--workers", type=int, metavar="K",
                   help="local processes (default: one per CPU)")
    i.add_argument("--cluster", metavar="ADDRESS",
                   help="run the trials on a cluster instead: a Dask scheduler "
                        "(tcp://host:8786) or Ray (ray://host:10001, or 'ray' for the "
                        "local one); needs pip install 'interact[cluster]' (Dask) or "
                        "'interact[ray]'")
    i.add_argument("--conditions", metavar="SPEC",
                   help="only the conditions matching e.g. h=1.0,force=strong")
    i.add_argument("--trees", type=int, default=300, metavar="N",
                   help="trees per parameter in the observer's classifiers (default 300)")
    i.add_argument("--out", metavar="DIR", help="write trials, tables, confusion matrices, "
                   "plots, the patterns' contact sheet and report.md here")
    i.add_argument("--no-sheet", action="store_true",
                   help="with --out: skip rendering the contact sheet")
    i.add_argument("--json", action="store_true", help="print one JSON object")
    i.add_argument("--quiet", action="store_true", help="no progress bar")
    i.set_defaults(func=run_impacts)

    s = verbs.add_parser(
        "study", help="the participant study (§6.2): watch reactions in a window, name the push",
        description=(
            "A window shows the reaction to a randomly drawn Figure 9 condition; replay it as "
            "often as you like (space), then choose θpos (1 2 3), θdir (4 5 6), h (7 8 9) and "
            "|F| (W weak, S strong) and confirm with Enter; the next trial follows. Answers "
            "go to DIR/study-PARTICIPANT.csv, one row per trial, as they are given."))
    _common(s)
    add_keyframes_option(s, help="keyframe set the characters are posed by (FILE or a "
                         "shipped set's name; default: configs/keyframes/paper.toml)")
    s.add_argument("--trials", type=int, default=20, metavar="N", help="trials (default 20)")
    s.add_argument("--participant", default="p1", metavar="ID",
                   help="who is answering: names the CSV, study-ID.csv (default p1)")
    s.add_argument("--seed", type=int, metavar="S",
                   help="draw the trials from this seed (default: from the clock)")
    s.add_argument("--out", default="out/study", metavar="DIR",
                   help="where the participant's CSV goes (default out/study)")
    s.add_argument("--size", default="1280x720", metavar="WxH",
                   help="window size in pixels (default 1280x720)")
    s.set_defaults(func=run_study)

    r = verbs.add_parser(
        "report", help="merge participants' CSVs: Table 1 for people, the observer, the paper",
        description=(
            "Read every participant CSV (from `experiment study`) and observer table.csv (from "
            "`experiment impacts --out`) under the given files or folders; print Table 1 for "
            "the people side by side with the observer and the paper, and write report.md, "
            "table.csv and table.png."))
    r.add_argument("paths", nargs="+", metavar="DIR", help="folders or CSV files")
    r.add_argument("--out", metavar="DIR", help="where the merged report goes (default: "
                   "the first DIR)")
    r.add_argument("--json", action="store_true", help="print one JSON object")
    r.set_defaults(func=run_report)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", help="simulation config TOML (default: configs/paper.toml)")
    p.add_argument("--experiment", metavar="FILE",
                   help="trials and nuisance model TOML (default: configs/experiment.toml)")


def run_impacts(args: argparse.Namespace) -> int:
    from interact.experiment import report
    from interact.experiment.design import load_protocol, select_conditions
    from interact.experiment.impacts import run_impacts as run
    from sim.config import load_sim_config
    from sim.keyframes import load_keyframe_set

    cfg = load_sim_config(args.config)
    kset = load_keyframe_set(args.keyframes)  # a set that does not load: refused before trials
    proto = load_protocol(args.experiment)
    conditions = select_conditions(args.conditions)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise UserError(f"--workers {workers}: must be at least 1")
    if args.trees < 1:
        raise UserError(f"--trees {args.trees}: must be at least 1")
    out = Path(args.out) if args.out else None
    if out is not None and out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    start = time.perf_counter()
    result = run(cfg, proto, conditions, args.trials, args.seed, workers, args.cluster,
                 quiet=args.quiet or args.json, trees=args.trees, keyframes=args.keyframes)
    elapsed = time.perf_counter() - start
    written = report.write_impacts(result, out, sheet=not args.no_sheet) if out else []
    if args.json:
        print(json.dumps(report.impacts_json(result)))
        return 0
    print(f"interact experiment impacts: {len(result.records)} trials ({len(conditions)} "
          f"conditions x {args.trials} seeds for training, as many for testing) of "
          f"{cfg.source}, posed by {kset.path}, in {elapsed:.0f} s")
    print()
    for line in report.table_text(report.impacts_rows(result)):
        print(line)
    print()
    for line in report.findings(cfg, [r.spec.condition for r in result.test],
                                result.predicted):
        print(line)
    print(f"motion patterns: {len(result.groups)} distinct (the paper: about 30)")
    if written:
        print(f"wrote {len(written)} files to {out}/ (report.md, table.png"
              + (", patterns.png" if not args.no_sheet else "") + ", CSVs)")
    else:
        print("(--out DIR for the trials, confusion matrices, plots, contact sheet, report)")
    return 0


def run_study(args: argparse.Namespace) -> int:
    from interact.experiment.design import load_protocol
    from interact.experiment.study import run_study as run
    from render.offscreen import parse_size
    from sim.config import load_sim_config

    if args.trials < 1:
        raise UserError(f"--trials {args.trials}: must be at least 1")
    from sim.keyframes import load_keyframe_set

    cfg = load_sim_config(args.config)
    proto = load_protocol(args.experiment)
    load_keyframe_set(args.keyframes)  # a set that does not load: refused before the trials
    seed = args.seed if args.seed is not None else time.time_ns() % 2**31
    path = run(cfg, proto, args.trials, args.participant, seed, Path(args.out),
               parse_size(args.size), args.keyframes)
    print(f"answers in {path}")
    return 0


def run_report(args: argparse.Namespace) -> int:
    from interact.experiment import report

    answers, tables = report.study_files(args.paths)
    if not answers and not tables:
        raise UserError(f"{' '.join(args.paths)}: no participant CSVs (from `experiment "
                        "study`) and no table.csv (from `experiment impacts --out`)")
    rows = [report.paper_row()]
    for t in tables:
        rows += [r for r in report.read_table_csv(t) if not r.source.startswith("paper")]
    people = None
    records = report.read_answers(answers)
    if records:
        people = report.answer_scores(records)
        n_people = len({r["participant"] for r in records})
        rows.append(report.scores_row(f"people ({n_people} participants)", people))
    out = Path(args.out or (args.paths[0] if Path(args.paths[0]).is_dir()
                            else Path(args.paths[0]).parent))
    written = report.write_merged(out, rows, people, answers, tables)
    if args.json:
        print(json.dumps(report.merged_json(rows)))
        return 0
    for line in report.table_text(rows):
        print(line)
    print(f"wrote {', '.join(str(p) for p in written)}", file=sys.stderr)
    return 0
