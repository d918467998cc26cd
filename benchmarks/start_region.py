"""Where a sweep's runs started and where they ended: does a setting *discover* double strokes?

An exploratory reading of a finished sweep (not part of the pre-registered tests of
docs/experiments.md).  Every run records its start action (``run.json``: the per-seed
initial policy mu(0), the same for every setting of a seed).  This plays each distinct
start action ``--takes`` times on the simulated rig, with the config of the baseline
setting's run on that pattern and seed (realism on, as in the grid), and scores the takes
as the evaluation scores a final policy (``zrob_imrl.outcome``).  A *double-stroke
start* is a start that would already count as a double-stroke run.

Printed per setting: double-stroke runs among the runs that started at a double-stroke
start and among those that started clean (a setting that discovers double strokes has
many in the second group), and how far the final policy's (f, A) moved from the start's,
on average over the arms (Hz and amplitude).

    python benchmarks/start_region.py results/intrinsic-fresh [--takes 10] [--baseline ext]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np


def start_outcome(run_dir: Path, takes: int) -> dict:
    """The start action of the run at ``run_dir`` played ``takes`` times: mean recall and multi."""
    from zrob_imrl.env import DrumEnv
    from zrob_imrl.outcome import double_stroke_run, take_outcome
    from zrob_imrl.score import load_midi
    from zrob_imrl.train import Run

    run = Run.open(run_dir)
    cfg = run.cfg
    pattern = load_midi(run.midi, cfg)
    action = np.asarray(run.info["start_action"], float)
    notes, arms = np.array(pattern.times), [n.arm for n in pattern.notes]
    env = DrumEnv(cfg, pattern=pattern)
    try:
        out = []
        for _ in range(takes):
            res = env.evaluate(action)
            out.append(take_outcome(res.onsets.times, notes, cfg.reward.window, list(res.take.hits), arms,
                                    res.onsets.strengths))
    finally:
        env.close()
    multi = float(np.mean([x["multi"] for x in out]))
    recall = float(np.mean([x["recall"] for x in out]))
    return {"multi": multi, "recall": recall, "double": double_stroke_run(multi, recall)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", type=Path, help="a sweep directory (OUT of zrob sweep)")
    ap.add_argument("--takes", type=int, default=10)
    ap.add_argument("--baseline", default="ext", help="the setting whose run configs play the starts")
    args = ap.parse_args(argv)
    runs = sorted(args.sweep.glob("runs/*/*/seed-*/eval.json"))
    if not runs:
        print(f"{args.sweep}: no finished runs (runs/<pattern>/<setting>/seed-<n>/eval.json)", file=sys.stderr)
        return 2
    rows, where = [], {}
    for ev in runs:
        d = ev.parent
        info = json.loads((d / "run.json").read_text())
        e = json.loads(ev.read_text())
        moved = [(abs(e["params"][arm]["f"] - p["f"]), abs(e["params"][arm]["A"] - p["A"]))
                 for arm, p in info["start_params"].items()]
        row = {"pattern": d.parent.parent.name, "setting": d.parent.name, "seed": d.name,
               "double": bool(e["double_run"]), "df": float(np.mean([m[0] for m in moved])),
               "dA": float(np.mean([m[1] for m in moved]))}
        rows.append(row)
        key = (row["pattern"], row["seed"])   # the baseline's run plays the start, else the first one
        if row["setting"] == args.baseline or key not in where:
            where[key] = d
    starts = {key: start_outcome(d, args.takes) for key, d in where.items()}
    n_double = sum(s["double"] for s in starts.values())
    print(f"{len(starts)} starts (pattern x seed), {n_double} of them double-stroke starts "
          f"({args.takes} takes each, configs of `{args.baseline}`)")
    print(f"{'setting':<16} {'runs':>4}  {'double runs | double start':>27}  {'double runs | clean start':>26}"
          f"  {'|df| Hz':>8}  {'|dA|':>6}")
    for setting in sorted({r["setting"] for r in rows}):
        rs = [r for r in rows if r["setting"] == setting]
        from_double = [r for r in rs if starts[r["pattern"], r["seed"]]["double"]]
        from_clean = [r for r in rs if not starts[r["pattern"], r["seed"]]["double"]]
        print(f"{setting:<16} {len(rs):>4}  {sum(r['double'] for r in from_double):>20} of {len(from_double):>3}"
              f"  {sum(r['double'] for r in from_clean):>19} of {len(from_clean):>3}"
              f"  {statistics.median(r['df'] for r in rs):>8.3f}  {statistics.median(r['dA'] for r in rs):>6.3f}")
    print("|df|, |dA|: median over the runs of the mean over the arms of |final - start|")
    return 0


if __name__ == "__main__":
    sys.exit(main())
