"""Benchmark: onset detection time per simulated take, rules against the onset model.

Training detects the onsets of every take (5000 per paper-scale run), often in two
processes side by side (``reproduce_paper.py --jobs 2``).  This times
``detect_onsets`` on the simulated rig's takes for both methods, in one process and
in ``--jobs`` processes at once, and prints the medians and their ratio.

    python benchmarks/bench_onsets_sim.py [--takes 40] [--jobs 2]
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

MIDI = Path(__file__).resolve().parent.parent / "midi" / "straight_eighths.mid"


def _times(n: int) -> dict[str, float]:
    from zrob_imrl import load_config
    from zrob_imrl.audio.onsets import detect_onsets
    from zrob_imrl.config import OnsetConfig
    from zrob_imrl.latent import plan_from_action
    from zrob_imrl.rig import SimRig
    from zrob_imrl.score import load_midi

    cfg = load_config()
    pattern, rig, rng = load_midi(MIDI, cfg), SimRig(cfg), np.random.default_rng(0)
    takes = [rig.perform(plan_from_action(pattern, rng.uniform(-1, 1, 4), cfg)) for _ in range(n)]
    out = {}
    for method in ("rules", "learned"):
        p = OnsetConfig(method=method)
        detect_onsets(takes[0].audio, takes[0].sr, p)  # warm-up
        per = []
        for take in takes:
            t = time.perf_counter()
            detect_onsets(take.audio, take.sr, p)
            per.append((time.perf_counter() - t) * 1e3)
        out[method] = float(np.median(per))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--takes", type=int, default=40)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    print(f"bench_onsets_sim: median ms per simulated take ({MIDI.name}, {args.takes} random actions)")
    one = _times(args.takes)
    with ProcessPoolExecutor(args.jobs) as ex:
        side = list(ex.map(_times, [args.takes] * args.jobs))
    par = {m: float(np.median([s[m] for s in side])) for m in one}
    for label, t in (("1 process", one), (f"{args.jobs} processes", par)):
        print(f"  {label:12s} rules {t['rules']:6.1f} ms  learned {t['learned']:6.1f} ms  "
              f"learned / rules {t['learned'] / t['rules']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
