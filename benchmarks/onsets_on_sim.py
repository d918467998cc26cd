"""Onset detection on the simulated rig's audio, against the simulated contacts.

For random actions on every shipped pattern, compares ``detect_onsets`` on the take's
audio with the simulator's ground-truth hits (those at least ``--min-velocity`` of the
take's loudest), in pattern time (the take's ``t0`` removes ``audio.latency``), matched
one to one within +-20 ms,
and breaks the misses down by the gap to the previous contact.

    python benchmarks/onsets_on_sim.py [--takes 12] [--min-velocity 0.2] [--set onsets.model=shipped:1]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from zrob_imrl import load_config
from zrob_imrl.audio.onsets import detect_onsets
from zrob_imrl.latent import plan_from_action
from zrob_imrl.rig import SimRig
from zrob_imrl.reward import match_times
from zrob_imrl.score import load_midi

MIDI = Path(__file__).resolve().parent.parent / "midi"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--takes", type=int, default=12, help="random actions per pattern")
    ap.add_argument("--min-velocity", type=float, default=0.2, help="contacts this fraction of the loudest count")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override, e.g. onsets.model=shipped:1 (another detector)")
    args = ap.parse_args(argv)
    cfg = load_config(overrides=args.set)
    rng = np.random.default_rng(args.seed)
    n_ref = n_est = 0
    missed_gaps: list[float] = []
    errs: list[float] = []
    for midi in sorted(MIDI.glob("*.mid")):
        pattern = load_midi(midi, cfg)
        rig = SimRig(cfg)
        for _ in range(args.takes):
            take = rig.perform(plan_from_action(pattern, rng.uniform(-1, 1, 4), cfg))
            vmax = max([h.velocity for h in take.hits] or [1.0])
            ref = sorted(h.time for h in take.hits if h.velocity >= args.min_velocity * vmax)
            est = list(detect_onsets(take.audio, take.sr, cfg.onsets).times + take.t0)
            m = match_times(ref, est, 0.02)
            n_ref, n_est = n_ref + len(ref), n_est + len(est)
            errs += [abs(e) for e in m.errors if np.isfinite(e)]
            missed_gaps += [ref[i] - ref[i - 1] if i else np.inf for i in range(len(ref)) if np.isnan(m.errors[i])]
    tp = n_ref - len(missed_gaps)
    g = np.array(missed_gaps)
    print(f"onsets_on_sim: {args.takes} random actions x {len(list(MIDI.glob('*.mid')))} patterns, "
          f"contacts >= {args.min_velocity:.0%} of the loudest")
    print(f"  contacts {n_ref}, detected {n_est}, matched {tp}, missed {len(g)}, extra {n_est - tp}, "
          f"F1@20ms {2 * tp / (n_ref + n_est):.3f}, median error {1e3 * np.median(errs):.2f} ms")
    print(f"  missed by gap to the previous contact: < 25 ms {int((g < 0.025).sum())}, "
          f"25-35 ms {int(((g >= 0.025) & (g < 0.035)).sum())}, >= 35 ms {int((g >= 0.035).sum())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
