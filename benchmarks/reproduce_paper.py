"""The paper's experiment in simulation: five patterns, extrinsic vs extrinsic + intrinsic.

It runs the shipped grid ``configs/sweeps/paper.yaml`` through ``zrob sweep``
(``zrob_imrl.sweep``: Ray, resumable; paper scale by default: N = 200 episodes of T = 25
steps, 3 seeds), whose report plays each run's final policy ``--takes`` times and
measures the played onsets against the MIDI (``zrob_imrl.outcome.evaluate``):

- episodic reward (sum of r over an episode) over the first and the last 10 episodes;
- precision, recall and F1 of the onsets against the notes at the reward's window
  (+-50 ms, one-to-one);
- extra strokes per take, and the share of notes followed by a double or triple stroke
  (an extra onset, matched to no note, 25-120 ms after the note's onset, 10 ms or more
  before the next note).

It writes a Markdown table (into the README between the ``results`` markers, and to
``OUT/results.md``), the training figures (paper Figs. 12-13) and one Fig. 14 per
pattern and setting.  Nothing is tuned here: the table is what the runs give.  Killed,
it continues where it stopped when started again with the same options.

    python benchmarks/reproduce_paper.py [--repeats 3] [--jobs 2] [--episodes 200] [--steps 25]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
GRID = ROOT / "configs" / "sweeps" / "paper.yaml"
PATTERNS = [Path(p).stem for p in yaml.safe_load(GRID.read_text())["patterns"]]


def _fmt(values: list[float], digits: int = 2) -> str:
    a = np.array(values)
    return f"{a.mean():.{digits}f} ± {a.std():.{digits}f}" if len(a) > 1 else f"{a.mean():.{digits}f}"


def table(results: list[dict], episodes: int, steps: int, repeats: int, takes: int) -> str:
    lines = [f"Simulated pair, N = {episodes} episodes of T = {steps} steps, {repeats} runs per row "
             f"(mean ± SD over runs), {takes} takes of each final policy; onsets matched to notes at the reward's window (±50 ms).",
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


def paper_grid(args: argparse.Namespace):
    """The shipped grid with this script's options on top."""
    from zrob_imrl.sweep import SweepError, grid_from_dict

    data = yaml.safe_load(GRID.read_text())
    names = [p for p in args.patterns.split(",") if p]
    unknown = sorted(set(names) - set(PATTERNS))
    if unknown:
        raise SweepError(f"--patterns: {', '.join(unknown)} not in {GRID.name} ({', '.join(PATTERNS)})")
    data["patterns"] = [p for p in data["patterns"] if Path(p).stem in names]
    data["settings"] = {k: v for k, v in data["settings"].items() if k in args.rewards.split(",")}
    data["seeds"] = {"from": 0, "count": args.repeats}
    data["set"] = list(args.set)
    data["evaluate"] = {"takes": args.takes}
    if (args.episodes, args.steps) != (data["episodes"], data["steps"]):
        data["name"] = f"paper-N{args.episodes}-T{args.steps}"  # its own sweep directory
    data["episodes"], data["steps"] = args.episodes, args.steps
    return grid_from_dict(data, GRID.parent, source=f"grid {str(GRID)!r}")


def main(argv: list[str] | None = None) -> int:
    from zrob_imrl.errors import ZRobError
    from zrob_imrl.sweep import plan, run_outcome, run_state, run_sweep
    from zrob_imrl.sweep_report import report

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--repeats", type=int, default=3, help="seeds per pattern and setting")
    ap.add_argument("--takes", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=2, help="runs at once (local Ray on this many cores)")
    ap.add_argument("--patterns", default=",".join(PATTERNS))
    ap.add_argument("--out", default=str(ROOT / "docs" / "results"), help="table and figures")
    ap.add_argument("--sweep", default=None, help="the sweep directory (default sweeps/<grid name>)")
    ap.add_argument("--readme", default=str(ROOT / "README.md"))
    ap.add_argument("--no-readme", action="store_true")
    ap.add_argument("--evaluate-only", action="store_true",
                    help="skip training: play the finished runs' policies again and re-make the table")
    ap.add_argument("--rewards", default="ext,int", help="which settings of the grid to run: ext, int or both")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override for every run, e.g. curiosity.normalize=true (repeatable)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    try:
        grid = paper_grid(args)
        sweep_dir = Path(args.sweep) if args.sweep else ROOT / "sweeps" / grid.name
        failed = []
        if args.evaluate_only:
            report(sweep_dir, replay=True)
        else:
            t = time.time()
            res = run_sweep(grid, sweep_dir, max_concurrent=args.jobs, num_cpus=args.jobs)
            failed = res.failed
            print(f"sweep {sweep_dir}: {len(res.finished)} runs trained in {time.time() - t:.0f} s, "
                  f"{len(res.skipped)} were finished, {len(failed)} failed", flush=True)
        specs = [s for s in plan(grid, sweep_dir) if run_state(s.path) == "done"]
        results = [run_outcome(s.path, args.takes) for s in specs]
    except ZRobError as exc:
        print(f"reproduce_paper: error: {exc}", file=sys.stderr)
        return 2
    if not results:
        print("reproduce_paper: no finished run to report", file=sys.stderr)
        return 1
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    text = table(results, args.episodes, args.steps, args.repeats, args.takes)
    (out / "results.md").write_text(text)
    print(text)
    figures(results, out)
    if not args.no_readme:
        write_readme(text, Path(args.readme))
    for key, reason in failed:
        print(f"failed: {key}: {reason}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
