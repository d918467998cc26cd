"""Identifiability, measured: fit stand-in rigs from 60 designed takes, fitted vs hidden.

    nice -n 10 python benchmarks/bench_identify.py [--standins 5] [--takes 60]

For each stand-in (``rig: standin``, ``configs/standin.yaml`` with ``standin.seed`` = 1, 2,
...) the takes of ``zrob calibrate --identify`` are played and recorded, ``zrob_imrl.identify``
fits them, and the table compares each fitted value with the hidden one, which only this
benchmark reads (``draw_hidden``).  Targets (issue 18): k and c within 10 % per arm, the
rest angle within 0.05 rad.  ``local SD`` is the Cramer-Rao bound at the hidden values from
the onsets' timing (SIGMA_T) and strengths (SIGMA_S) alone: where it is large the onsets do
not pin the parameter, whatever the optimiser does.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from zrob_imrl.calibrate import record_identification  # noqa: E402
from zrob_imrl.config import load_config  # noqa: E402
from zrob_imrl.identify import ARM_FREE, SHARED_FREE, Model, identify, load_takes  # noqa: E402
from zrob_imrl.rig import make_rig  # noqa: E402
from zrob_imrl.standin import draw_hidden  # noqa: E402


def hidden_values(cfg) -> dict[str, float]:
    h = draw_hidden(cfg)
    out = {f"{n}.{a}": getattr(h.arms[a], n) for a in cfg.arm_names for n, _, _ in ARM_FREE}
    out.update(height=h.drum.height, k_c=h.drum.k_c, latency=h.latency)
    out.update({f"gain.{a}": g for a, g in h.gains.items()})
    return out


def unit_x(model: Model, values: dict[str, float]) -> np.ndarray:
    """CMA's unit vector for ``values`` (the inverse of Model.candidate)."""
    cfg, x = model.cfg, []
    start = {"height": cfg.drum.height, "k_c": cfg.drum.k_c, "latency": cfg.acoustics.latency}
    for a in cfg.arms:
        for n, kind, sc in ARM_FREE:
            s0, v = getattr(a.physics, n), values[f"{n}.{a.name}"]
            x.append(math.log(v / s0) / sc if kind == "log" else (v - s0) / sc)
    for n, kind, sc in SHARED_FREE:
        s0, v = start[n], values[n]
        x.append(math.log(v / s0) / sc if kind == "log" else (v - s0) / sc)
    return np.array(x)


def local_sd(model: Model, x: np.ndarray, eps: float = 0.05) -> np.ndarray:
    """Cramer-Rao SD (unit space) of each parameter from the stroke's first hits' times
    and log speeds, by central differences at ``x``."""
    def feats(x):
        c = model.candidate(x)
        return [model.simulate(c, tk) for tk in model.takes]

    from zrob_imrl.identify import SIGMA_S, SIGMA_T

    base = feats(x)
    cols = []
    for i in range(len(x)):
        xp, xm = x.copy(), x.copy()
        xp[i] += eps
        xm[i] -= eps
        col = []
        for b, p, q in zip(base, feats(xp), feats(xm)):
            n = int(b[3].sum())
            if int(p[3].sum()) != n or int(q[3].sum()) != n or len(p[0]) != len(b[0]) or len(q[0]) != len(b[0]):
                col.append(np.full(2 * n, np.nan))
                continue
            f = b[3]
            col.append(np.r_[(p[0][f] - q[0][f]) / (2 * eps) / SIGMA_T,
                             (np.log(p[2][f]) - np.log(q[2][f])) / (2 * eps) / SIGMA_S])
        cols.append(np.concatenate(col))
    J = np.array(cols).T
    J = J[~np.isnan(J).any(axis=1)]
    F = J.T @ J
    F[model.k_c_index, model.k_c_index] += 1.0  # the prior
    return np.sqrt(np.diag(np.linalg.pinv(F)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--standins", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--takes", type=int, default=60)
    ap.add_argument("--restarts", type=int, default=2)
    ap.add_argument("--evals", type=int, default=800)
    ap.add_argument("--processes", type=int, default=2)
    args = ap.parse_args()
    scales = {n: (kind, sc) for n, kind, sc in ARM_FREE + SHARED_FREE}
    passes, total, cpu0 = 0, 0, time.process_time()
    summary: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for s in range(args.first_seed, args.first_seed + args.standins):
            cfg = load_config(ROOT / "configs" / "standin.yaml", [f"standin.seed={s}"])
            run = Path(tmp) / f"standin-{s}"
            with make_rig(cfg) as rig:
                record_identification(rig, cfg, run, takes=args.takes)
            t0 = time.time()
            fit = identify([run], restarts=args.restarts, evals=args.evals, processes=args.processes,
                           progress=None)
            hid = hidden_values(cfg)
            model = Model(*load_takes([run]))
            sd = dict(zip(model.names(), local_sd(model, unit_x(model, hid))))
            print(flush=True)
            print(f"stand-in {s}: {fit.takes} takes, fit {time.time() - t0:.0f} s wall, cost {fit.best.cost:.2f}, "
                  f"{100 * fit.matched:.1f} % matched, timing RMS {fit.timing_rms_ms:.2f} ms, "
                  f"restart costs {[round(r.cost, 2) for r in fit.restarts]}")
            print(f"  {'parameter':<16} {'hidden':>11} {'fitted':>11} {'error':>9} {'+- restarts':>11} "
                  f"{'local SD':>9}  target")
            for k, v in fit.values.items():
                name = k.split(".")[0]
                h = hid[k]
                kind, sc = scales.get(name, ("log", None))
                rel = kind == "log"
                err = (v / h - 1) if rel else (v - h)
                spread = fit.spread[k] / h if rel else fit.spread[k]
                loc = "" if sc is None else (f"{sc * sd[k]:.3g}" if sc is not None else "")
                target, ok = "", None
                if name in ("k", "c"):
                    ok = abs(err) <= 0.10
                    target = f"10 %: {'PASS' if ok else 'FAIL'}"
                elif name == "phi_rest":
                    ok = abs(err) <= 0.05
                    target = f"0.05 rad: {'PASS' if ok else 'FAIL'}"
                if ok is not None:
                    passes, total = passes + int(ok), total + 1
                summary.setdefault(k, []).append(err)
                e = f"{100 * err:+8.1f}%" if rel else f"{err:+9.4f}"
                sp = f"{100 * spread:10.1f}%" if rel else f"{spread:11.4f}"
                print(f"  {k:<16} {h:11.5g} {v:11.5g} {e} {sp} {loc:>9}  {target}", flush=True)
    print(f"\n{passes} of {total} targets met (k, c within 10 %, phi_rest within 0.05 rad)")
    print(f"{'parameter':<16} {'mean |error|':>12} {'max |error|':>12}  (relative for log-scaled, absolute else)")
    for k, errs in summary.items():
        a = np.abs(errs)
        print(f"{k:<16} {a.mean():12.4g} {a.max():12.4g}")
    print(f"CPU of this process {time.process_time() - cpu0:.0f} s (the fits ran in {args.processes} worker processes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
