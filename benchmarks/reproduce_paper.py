"""The paper's experiment in simulation: five patterns, extrinsic vs extrinsic + intrinsic.

For every shipped MIDI file and both reward settings it trains ``--repeats`` runs
(paper scale by default: N = 200 episodes of T = 25 steps), then plays each run's final
policy ``--takes`` times and measures how the played onsets relate to the MIDI:

- episodic reward (sum of r over an episode) over the first and the last 10 episodes;
- precision, recall and F1 of the onsets against the notes at +-20 ms (one-to-one);
- extra strokes per take, and the share of notes followed by a double or triple stroke
  (an extra onset, matched to no note, 25-120 ms after the note's onset, before the next note).

It writes a Markdown table (into the README between the ``results`` markers, and to
``OUT/results.md``), the training figures (paper Figs. 12-13) and one Fig. 14 per
pattern and setting.  Nothing is tuned here: the table is what the runs give.

    python benchmarks/reproduce_paper.py [--repeats 3] [--jobs 2] [--episodes 200] [--steps 25]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PATTERNS = ["straight_eighths", "waltz_3_4", "triplets", "syncopated", "accented"]


def _train(job: tuple[str, bool, int, int, int, str, tuple[str, ...]]) -> str:
    name, intrinsic, seed, episodes, steps, runs_dir, extra = job
    from zrob_imrl.train import train

    run = train(midi=ROOT / "midi" / f"{name}.mid", intrinsic=intrinsic, episodes=episodes, steps=steps,
                seed=seed, quiet=True, overrides=[f"train.runs_dir={runs_dir}", *extra])
    return str(run.path)


def multi_strokes(onsets: np.ndarray, pairs: list[tuple[int, int]], notes: np.ndarray) -> int:
    """How many played notes are followed by a double or triple stroke: an extra onset (one
    matched to no note) 25-120 ms after the note's onset and 10 ms or more before the
    next note.  ``pairs``: (note, onset) index pairs of the one-to-one match.  Only extra
    onsets count: with notes 125 ms apart, the next note's own stroke played 10-20 ms
    early would otherwise count as a rebound."""
    matched = {o for _, o in pairs}
    extra = np.array([t for i, t in enumerate(onsets) if i not in matched])
    count = 0
    for n, o in pairs:
        t, nxt = onsets[o], notes[n + 1] if n + 1 < len(notes) else np.inf
        count += int(np.any((extra > t + 0.025) & (extra < min(t + 0.120, nxt - 0.010))))
    return count


def evaluate(path: str, takes: int) -> dict:
    from zrob_imrl.play import play
    from zrob_imrl.reward import match_onsets
    from zrob_imrl.train import Run

    run = Run.open(path)
    cfg = run.cfg
    pattern, played = play(run, cfg, repeat=takes)
    m = run.metrics()
    T = run.info["steps"]
    r = np.array([x["r"] for x in m]).reshape(-1, T).sum(axis=1)
    r_ext = np.array([x["r_ext"] for x in m]).reshape(-1, T).sum(axis=1)
    notes = np.array(pattern.times)
    prec, rec, extra, multi = [], [], [], []
    for t in played:
        match = match_onsets(t.onsets, pattern, 0.020)
        hits = len(match.pairs)
        prec.append(hits / max(len(t.onsets), 1))
        rec.append(hits / len(notes))
        extra.append(len(t.onsets) - hits)
        multi.append(multi_strokes(t.onsets.times, match.pairs, notes) / len(notes))
    p, q = float(np.mean(prec)), float(np.mean(rec))
    return {"path": path, "midi": run.info["midi"], "intrinsic": run.info["intrinsic"],
            "r_first": float(r[:10].mean()), "r_last": float(r[-10:].mean()),
            "r_ext_first": float(r_ext[:10].mean()), "r_ext_last": float(r_ext[-10:].mean()),
            "precision": p, "recall": q, "f1": 0.0 if p + q == 0 else 2 * p * q / (p + q),
            "extra": float(np.mean(extra)), "multi": float(np.mean(multi)),
            "params": played[0].to_dict(pattern, cfg)["params"]}


def _fmt(values: list[float], digits: int = 2) -> str:
    a = np.array(values)
    return f"{a.mean():.{digits}f} ± {a.std():.{digits}f}" if len(a) > 1 else f"{a.mean():.{digits}f}"


def table(results: list[dict], episodes: int, steps: int, repeats: int, takes: int) -> str:
    lines = [f"Simulated pair, N = {episodes} episodes of T = {steps} steps, {repeats} runs per row "
             f"(mean ± SD over runs), {takes} takes of each final policy; onsets matched to notes at ±20 ms.",
             "",
             "| pattern | reward | episodic r, first 10 -> last 10 episodes | of which r_ext | F1 | recall | extra strokes / take | notes with a double/triple stroke |",
             "|---|---|---|---|---|---|---|---|"]
    for name in PATTERNS:
        for intrinsic in (False, True):
            rows = [x for x in results if x["midi"] == f"{name}.mid" and x["intrinsic"] == intrinsic]
            if not rows:
                continue
            lines.append(
                f"| {name} | {'ext + int' if intrinsic else 'ext'} | {_fmt([x['r_first'] for x in rows])} -> "
                f"{_fmt([x['r_last'] for x in rows])} | {_fmt([x['r_ext_first'] for x in rows])} -> "
                f"{_fmt([x['r_ext_last'] for x in rows])} | {_fmt([x['f1'] for x in rows])} | "
                f"{_fmt([x['recall'] for x in rows])} | {_fmt([x['extra'] for x in rows], 1)} | "
                f"{_fmt([100 * x['multi'] for x in rows], 0)} % |")
    return "\n".join(lines) + "\n"


def figures(results: list[dict], out: Path) -> None:
    from zrob_imrl.play import play
    from zrob_imrl.plots import plot_performance, plot_training
    from zrob_imrl.train import Run, episodic_groups

    groups = episodic_groups([Run.open(x["path"]) for x in results])
    plot_training(out, groups)
    for name in PATTERNS:
        for intrinsic in (False, True):
            rows = [x for x in results if x["midi"] == f"{name}.mid" and x["intrinsic"] == intrinsic]
            if rows:
                run = Run.open(rows[0]["path"])
                pattern, takes = play(run, repeat=3)
                plot_performance(out / f"fig14_{name}_{'int' if intrinsic else 'ext'}.png", takes,
                                 pattern.times, pattern.duration, title=f"{name}, {'ext + int' if intrinsic else 'ext'}")


def write_readme(text: str, readme: Path) -> None:
    start, end = "<!-- results:start -->", "<!-- results:end -->"
    body = readme.read_text()
    if start in body and end in body:
        a, b = body.index(start) + len(start), body.index(end)
        readme.write_text(body[:a] + "\n" + text + body[b:])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--takes", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--patterns", default=",".join(PATTERNS))
    ap.add_argument("--out", default=str(ROOT / "docs" / "results"), help="table and figures")
    ap.add_argument("--runs", default=None, help="where the run directories go (default OUT/runs)")
    ap.add_argument("--readme", default=str(ROOT / "README.md"))
    ap.add_argument("--no-readme", action="store_true")
    ap.add_argument("--evaluate-only", action="store_true", help="skip training, evaluate the runs in --runs")
    ap.add_argument("--rewards", default="ext,int", help="which rows to train: ext, int or both")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override for every run, e.g. curiosity.normalize=true (repeatable)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    runs_dir = Path(args.runs) if args.runs else out / "runs"
    out.mkdir(parents=True, exist_ok=True)
    names = [p for p in args.patterns.split(",") if p]
    kinds = {"ext": False, "int": True}
    rewards = [kinds[r] for r in args.rewards.split(",") if r]
    jobs = [(n, intrinsic, seed, args.episodes, args.steps, str(runs_dir), tuple(args.set))
            for n in names for intrinsic in rewards for seed in range(args.repeats)]
    if args.evaluate_only:  # the runs exist: evaluate them again (e.g. after changing this script)
        paths = sorted(str(p) for p in runs_dir.iterdir() if (p / "policy.pt").exists())
    else:
        t = time.time()
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            paths = list(pool.map(_train, jobs))
        print(f"trained {len(paths)} runs in {time.time() - t:.0f} s", flush=True)
    results = [evaluate(p, args.takes) for p in paths]
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    text = table(results, args.episodes, args.steps, args.repeats, args.takes)
    (out / "results.md").write_text(text)
    print(text)
    figures(results, out)
    if not args.no_readme:
        write_readme(text, Path(args.readme))
    return 0


if __name__ == "__main__":
    sys.exit(main())
