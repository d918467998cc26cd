"""Issue 18's measure: real takes to learn a pattern on a stand-in rig, from scratch and
pretrained on the simulator fitted to it.

    nice -n 10 python benchmarks/bench_sim2real.py --out bench-sim2real [--seeds 10] [--episodes 200]

Each seed ``s`` is a stand-in rig (``configs/standin.yaml`` with ``standin.seed = s``) and
a training seed.  The bench reads only what a real rig gives: the stand-in's hidden values
are never read (``zrob_imrl.standin.draw_hidden`` is not imported).  Per pattern and seed:

- *scratch*: train on the stand-in (``--episodes`` x ``--steps`` takes).  Its curve is the
  mean r_ext of each episode; its converged value ``C`` the mean over the last 20 % of the
  episodes; the threshold ``C - 0.1 |C|`` (within 10 %).
- *pretrained*: ``zrob calibrate --identify`` on the stand-in (``--id-takes`` designed takes,
  one identification per stand-in, shared by every pattern and counted in full for each),
  a run of ``--pretrain-episodes`` on the fitted simulator (``zrob_imrl.pretrain.sim_config``:
  the stand-in's config, the fitted overlay over it, ``rig: sim``), then a fine-tuning run
  on the stand-in that starts from it (``train(pretrain=RUN)``), as long as the scratch run.

With ``--compare-buffer`` each pretrained pair also fine-tunes a third run from the same
simulator run with its replay buffer carried over (``--pretrain-buffer``), reported on its
own lines.

Real takes to reach the threshold: ``T`` times the first episode ``e`` from which the mean
of episodes ``e .. e + 2`` (``--hold``) is at or above the threshold (reached and held),
plus, when pretrained, the identification's takes.  A run that never gets there counts
all its takes (shown with ``>``).  Printed per pattern and over all: the median takes of
each, the ratio of the medians with a bootstrap 95 % CI over seeds (pairs resampled),
whether the >= 5x target is met, and the final quality of both (the mean of the last 20 %).

Resumable: every job's result is a JSON file in ``OUT/results`` (skipped when present), and
every run a directory in ``OUT/runs`` that a new start resumes from its checkpoint; so a
killed bench started again with the same arguments continues.  Jobs run in a process pool
(``--processes``, default one per core); each job's CPU time (its process and its
children) is recorded, and the total printed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

PATTERNS = ("straight_eighths", "syncopated", "triplets")
TARGET = 5.0


# ------------------------------------------------------------------ the jobs (in workers)


def _cpu() -> float:
    """CPU seconds of this process and of its children that have ended (the take writer)."""
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def _write_json(path: Path, doc: dict) -> None:
    from zrob_imrl.fsio import atomic_write_text

    atomic_write_text(path, json.dumps(doc, indent=1) + "\n")


def standin_cfg(args: dict, seed: int, train: bool = True):
    from zrob_imrl.config import load_config

    sets = [f"standin.seed={seed}", f"seed={seed}", *args["sets"]]
    if train:
        sets += ["train.record=false", f"train.episodes={args['episodes']}", f"train.steps={args['steps']}"]
    return load_config(ROOT / "configs" / "standin.yaml", sets)


def _run(path: Path, start) -> "object":
    """The run at ``path``: resumed if a checkpoint is there, read if done, else started."""
    from zrob_imrl.train import Run, train

    if (path / "run.json").exists() and (path / "checkpoint.pt").exists():
        run = Run(path)
        if run.info.get("status") == "done":
            return run
        return train(resume=path, quiet=True)
    shutil.rmtree(path, ignore_errors=True)  # killed before its first checkpoint
    return start(path)


def curve(run) -> list[float]:
    """Mean r_ext of each complete episode."""
    m, T = run.metrics(), int(run.info["steps"])
    n = len(m) // T
    return [float(np.mean([x["r_ext"] for x in m[e * T:(e + 1) * T]])) for e in range(n)]


def fitted_of(out: Path, seed: int) -> Path:
    """Where stand-in ``seed``'s identification writes its overlay (the results' ``fitted``
    names the same file by the path the bench had when it ran)."""
    return Path(out) / "identify" / f"standin-{seed}" / "fitted.yaml"


def job_identify(args: dict, seed: int) -> dict:
    """``zrob calibrate --identify`` on stand-in ``seed``: its designed takes, the fit, the overlay."""
    from zrob_imrl.calibrate import record_identification
    from zrob_imrl.identify import identify, write_overlay
    from zrob_imrl.rig import make_rig

    t0, c0 = time.time(), _cpu()
    out = fitted_of(Path(args["out"]), seed).parent
    rec = out / "takes"
    shutil.rmtree(out, ignore_errors=True)  # a killed identification is done again whole
    out.mkdir(parents=True)
    cfg = standin_cfg(args, seed, train=False)
    with make_rig(cfg) as rig:
        record_identification(rig, cfg, rec, takes=args["id_takes"])
    fit = identify([rec], restarts=args["id_restarts"], evals=args["id_evals"], processes=1, progress=None)
    write_overlay(fit, out / "fitted.yaml")
    return {"kind": "identify", "seed": seed, "takes": args["id_takes"], "fitted": str(out / "fitted.yaml"),
            "matched": fit.matched, "timing_rms_ms": fit.timing_rms_ms, "cost": fit.best.cost,
            "converged": bool(fit.converged),
            "cpu_s": _cpu() - c0, "wall_s": time.time() - t0}


def job_scratch(args: dict, pattern: str, seed: int) -> dict:
    from zrob_imrl.train import train

    t0, c0 = time.time(), _cpu()
    midi = ROOT / "midi" / f"{pattern}.mid"
    cfg = standin_cfg(args, seed)
    run = _run(Path(args["out"]) / "runs" / f"scratch-{pattern}-s{seed}",
               lambda p: train(midi=midi, cfg=cfg, quiet=True, run_dir=p))
    return {"kind": "scratch", "pattern": pattern, "seed": seed, "steps": args["steps"], "curve": curve(run),
            "cpu_s": _cpu() - c0, "wall_s": time.time() - t0}


def job_buffer(args: dict, pattern: str, seed: int, id_takes: int) -> dict:
    """Fine-tune from the pretrained job's simulator run, with its replay buffer."""
    from zrob_imrl.train import Run, train

    t0, c0 = time.time(), _cpu()
    midi = ROOT / "midi" / f"{pattern}.mid"
    runs = Path(args["out"]) / "runs"
    fine = _run(runs / f"fineb-{pattern}-s{seed}",
                lambda p: train(midi=midi, cfg=standin_cfg(args, seed), quiet=True, run_dir=p,
                                pretrain=Run(runs / f"sim-{pattern}-s{seed}").path, pretrain_buffer=True))
    return {"kind": "buffer", "pattern": pattern, "seed": seed, "steps": args["steps"], "id_takes": id_takes,
            "curve": curve(fine), "pretrained_from": fine.info.get("pretrained_from"),
            "cpu_s": _cpu() - c0, "wall_s": time.time() - t0}


def job_pretrained(args: dict, pattern: str, seed: int, fitted: str, id_takes: int) -> dict:
    from zrob_imrl.pretrain import sim_config
    from zrob_imrl.train import train

    t0, c0 = time.time(), _cpu()
    midi = ROOT / "midi" / f"{pattern}.mid"
    cfg = standin_cfg(args, seed)
    runs = Path(args["out"]) / "runs"
    sim = sim_config(fitted, cfg, args["pretrain_episodes"])
    pre = _run(runs / f"sim-{pattern}-s{seed}", lambda p: train(midi=midi, cfg=sim, quiet=True, run_dir=p))
    c1 = _cpu()
    fine = _run(runs / f"fine-{pattern}-s{seed}",
                lambda p: train(midi=midi, cfg=cfg, quiet=True, run_dir=p, pretrain=pre.path))
    return {"kind": "pretrained", "pattern": pattern, "seed": seed, "steps": args["steps"], "id_takes": id_takes,
            "sim_curve": curve(pre), "curve": curve(fine), "pretrained_from": fine.info.get("pretrained_from"),
            "sim_cpu_s": c1 - c0, "cpu_s": _cpu() - c0, "wall_s": time.time() - t0}


# ------------------------------------------------------------------------ the analysis


def converged(c: list[float]) -> float:
    n = max(1, int(round(0.2 * len(c))))
    return float(np.mean(c[-n:]))


def takes_to(c: list[float], threshold: float, steps: int, hold: int) -> tuple[int, bool]:
    """Takes up to the first episode from which ``hold`` episodes average >= threshold."""
    for e in range(len(c)):
        window = c[e:e + hold]
        if len(window) == hold and np.mean(window) >= threshold:
            return (e + 1) * steps, True
    return len(c) * steps, False


def bootstrap_ratio(a: np.ndarray, b: np.ndarray, n: int = 4000, seed: int = 0) -> tuple[float, float]:
    """95 % CI of median(a) / median(b), resampling the (a, b) pairs."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(a), (n, len(a)))
    r = np.median(a[idx], axis=1) / np.median(b[idx], axis=1)
    return float(np.percentile(r, 2.5)), float(np.percentile(r, 97.5))


def analyse(results: dict, patterns: list[str], seeds: list[int], hold: int, kind: str = "pretrained") -> list[dict]:
    rows = []
    for pattern in patterns:
        for seed in seeds:
            s, p = results.get(("scratch", pattern, seed)), results.get((kind, pattern, seed))
            if s is None or p is None or not s["curve"] or not p["curve"]:
                continue
            C = converged(s["curve"])
            thr = C - 0.1 * abs(C)
            ts, s_ok = takes_to(s["curve"], thr, s["steps"], hold)
            tp, p_ok = takes_to(p["curve"], thr, p["steps"], hold)
            rows.append({"pattern": pattern, "seed": seed, "C": C, "threshold": thr, "scratch": ts, "scratch_ok": s_ok,
                         "pretrained": tp + p["id_takes"], "pretrained_ok": p_ok,
                         "first_episode": p["curve"][0], "final_pretrained": converged(p["curve"])})
    return rows


def report(rows: list[dict], patterns: list[str], title: str = "pretrained") -> None:
    def line(label: str, sel: list[dict]) -> None:
        if not sel:
            print(f"{label:<18} (no complete pairs yet)")
            return
        a = np.array([r["scratch"] for r in sel], float)
        b = np.array([r["pretrained"] for r in sel], float)
        ratio = float(np.median(a) / np.median(b))
        lo, hi = bootstrap_ratio(a, b) if len(sel) > 1 else (math.nan, math.nan)
        never_s = sum(not r["scratch_ok"] for r in sel)
        never_p = sum(not r["pretrained_ok"] for r in sel)
        met = "yes" if ratio >= TARGET else "no"
        met += " (CI above 5)" if lo >= TARGET else ""
        print(f"{label:<18} {len(sel):>5}  {np.median(a):>9.0f}{'>' if never_s else ' '} "
              f"{np.median(b):>9.0f}{'>' if never_p else ' '}  {ratio:6.2f} [{lo:5.2f}, {hi:5.2f}]  {met:<16}"
              f" {np.median([r['C'] for r in sel]):+8.4f} {np.median([r['final_pretrained'] for r in sel]):+8.4f}"
              f" {np.median([r['first_episode'] for r in sel]):+8.4f}   {never_s}/{never_p}")

    print(f"real takes to reach within 10 % of the scratch run's converged r_ext (median over seeds; {title} "
          "includes the identification's takes)")
    print(f"{'pattern':<18} {'seeds':>5}  {'scratch':>10} {'pretrained':>10}  {'ratio [95 % CI]':>21}  "
          f"{'>= 5x':<16} {'final r_ext: scratch, pretrained':>17} {'ep. 1':>8}   never s/p")
    for pattern in patterns:
        line(pattern, [r for r in rows if r["pattern"] == pattern])
    line("all", rows)


# ------------------------------------------------------------------------- the driver


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="results directory (resumed when it exists)")
    ap.add_argument("--seeds", type=int, default=10, help="stand-ins (and training seeds) 1..N")
    ap.add_argument("--patterns", default=",".join(PATTERNS), help="shipped MIDI patterns, comma separated")
    ap.add_argument("--episodes", type=int, default=200, help="episodes of the scratch and fine-tuning runs")
    ap.add_argument("--steps", type=int, default=25, help="takes per episode")
    ap.add_argument("--pretrain-episodes", type=int, default=200, help="episodes on the fitted simulator")
    ap.add_argument("--id-takes", type=int, default=60, help="designed takes of the identification")
    ap.add_argument("--id-restarts", type=int, default=2)
    ap.add_argument("--id-evals", type=int, default=400)
    ap.add_argument("--hold", type=int, default=3, help="episodes the threshold must hold on average")
    ap.add_argument("--processes", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--compare-buffer", action="store_true",
                    help="also fine-tune with the simulator run's replay buffer carried over")
    ap.add_argument("--set", action="append", default=[], dest="sets", metavar="KEY=VALUE",
                    help="a config override for every run (e.g. train.intrinsic=true)")
    ns = ap.parse_args()
    patterns = [p.strip() for p in ns.patterns.split(",") if p.strip()]
    for p in patterns:
        if not (ROOT / "midi" / f"{p}.mid").exists():
            ap.error(f"no shipped pattern {p!r} (midi/{p}.mid)")
    seeds = list(range(1, ns.seeds + 1))
    out = Path(ns.out)
    (out / "results").mkdir(parents=True, exist_ok=True)
    args = {k: getattr(ns, k) for k in ("out", "episodes", "steps", "pretrain_episodes", "id_takes", "id_restarts",
                                         "id_evals", "sets")}
    settings = out / "settings.json"
    # where the directory is does not count: a bench kept in git goes on in another clone
    same = {k: v for k, v in args.items() if k != "out"}
    if settings.exists() and {k: v for k, v in json.loads(settings.read_text()).items() if k != "out"} != same:
        ap.error(f"{out} holds a bench with other settings ({settings}); give another --out")
    _write_json(settings, {**args, "out": str(out)})

    results: dict[tuple, dict] = {}

    def path_of(key: tuple) -> Path:
        return out / "results" / ("-".join(str(k) for k in key) + ".json")

    def load(key: tuple) -> dict | None:
        p = path_of(key)
        return json.loads(p.read_text()) if p.exists() else None

    jobs: list[tuple] = [("identify", s) for s in seeds]
    jobs += [("scratch", p, s) for s in seeds for p in patterns]
    jobs += [("pretrained", p, s) for s in seeds for p in patterns]
    if ns.compare_buffer:
        jobs += [("buffer", p, s) for s in seeds for p in patterns]
    for key in jobs:
        doc = load(key)
        if doc is not None:
            results[key] = doc
    todo = [k for k in jobs if k not in results]
    total, done = len(jobs), len(jobs) - len(todo)
    print(f"{total} jobs ({len(seeds)} identifications, {len(patterns) * len(seeds)} scratch and as many "
          f"pretrained runs); {done} done before, {len(todo)} to run on {ns.processes} process(es)", flush=True)
    t0 = time.time()
    with ProcessPoolExecutor(ns.processes, mp_context=get_context("spawn")) as pool:
        running: dict = {}

        def ready(key: tuple) -> bool:
            if key[0] == "buffer":
                return ("pretrained", key[1], key[2]) in results
            return key[0] != "pretrained" or ("identify", key[2]) in results

        def submit() -> None:
            for key in [k for k in todo if k not in running.values() and ready(k)]:
                if key[0] == "identify":
                    fut = pool.submit(job_identify, args, key[1])
                elif key[0] == "scratch":
                    fut = pool.submit(job_scratch, args, key[1], key[2])
                elif key[0] == "buffer":
                    fut = pool.submit(job_buffer, args, key[1], key[2], results[("identify", key[2])]["takes"])
                else:
                    ident = results[("identify", key[2])]
                    fut = pool.submit(job_pretrained, args, key[1], key[2], str(fitted_of(out, key[2])), ident["takes"])
                running[fut] = key

        submit()
        while running:
            finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for fut in finished:
                key = running.pop(fut)
                doc = fut.result()  # a failing job stops the bench (its runs resume next time)
                _write_json(path_of(key), doc)
                results[key] = doc
                todo.remove(key)
                done += 1
                what = " ".join(str(k) for k in key)
                extra = (f"{100 * doc['matched']:.0f} % matched, timing RMS {doc['timing_rms_ms']:.2f} ms"
                         + ("" if doc.get("converged", True) else " (did not converge: its overlay is used anyway)")
                         if key[0] == "identify" else f"final r_ext {converged(doc['curve']):+.4f}")
                print(f"[{done}/{total}] {what}: {extra}, {doc['cpu_s']:.0f} CPU s "
                      f"({(time.time() - t0) / 60:.1f} min since start)", flush=True)
            submit()

    rows = analyse(results, patterns, seeds, ns.hold)
    summary = {"rows": rows}
    print()
    report(rows, patterns)
    if ns.compare_buffer:
        summary["buffer_rows"] = analyse(results, patterns, seeds, ns.hold, "buffer")
        print()
        report(summary["buffer_rows"], patterns, "pretrained with the simulator's replay buffer")
    _write_json(out / "summary.json", summary)
    kinds = ("identify", "scratch", "pretrained") + (("buffer",) if ns.compare_buffer else ())
    cpu = {k: sum(d["cpu_s"] for key, d in results.items() if key[0] == k) for k in kinds}
    n = {k: sum(1 for key in results if key[0] == k) for k in cpu}
    print("CPU s: " + ", ".join(f"{k} {cpu[k]:.0f} ({cpu[k] / max(1, n[k]):.0f} per job)" for k in cpu)
          + f"; total {sum(cpu.values()):.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
