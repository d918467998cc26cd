"""Self-calibration on drums never heard: the onset detector with and without ``zrob calibrate --onsets``.

For each drum (hydrogen-drumkits snares that the shipped model's training leaves out):
the stand-in rig (``configs/standin.yaml``, hidden seed 2) plays through one recording of the
drum and ``calibrate_onsets`` fine-tunes the shipped model on its single strokes (the
defaults of ``zrob calibrate --onsets``: 16 soft and 4 loud strokes, 160 scenes, 6 epochs).
Then three detectors are scored on what calibrating did not use:

- ``shipped``: the shipped model;
- ``threshold``: the shipped model with ``min_prob`` chosen per drum, on scenes of the
  calibration strokes, from 0.3-0.8 (the other way to adapt: no training);
- ``calibrated``: the fine-tuned model.

``scenes``: the drum's *other* recordings (another velocity layer or take of the same drum),
placed as ``benchmarks/onsets_loso.py`` places them (clean, noise, whine, reverb, servo
clicks; rebounds at 20-70 %), F1 at +-20 ms, rebound recall binned by level against the
tail, extra detections, detections on clips without strokes.  ``rig``: takes of the soft arm
of the stand-in playing the calibration recording, scored against the simulator's contacts.

    nice -n 10 python benchmarks/bench_onsets_calibrate.py [--scenes 6] [--takes 40] [--seed 0] [--only DRUM ...]

About 4 minutes on the loaded 2-core machine (one torch thread); deterministic.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import onset_scenes as S  # noqa: E402
import onsets_loso as L  # noqa: E402

from zrob_imrl import calibrate as C  # noqa: E402
from zrob_imrl.audio.onset_model import default_model  # noqa: E402
from zrob_imrl.audio.onset_tuning import drum_scene  # noqa: E402
from zrob_imrl.audio.onsets import detect_onsets  # noqa: E402
from zrob_imrl.config import load_config  # noqa: E402
from zrob_imrl.reward import match_times  # noqa: E402
from zrob_imrl.standin import StandinRig  # noqa: E402

SR = 44100
KIT = S.KITS
#: drum -> (the recording the rig plays for calibrating, the glob of the drum's recordings)
DRUMS = {
    "Colombo": ("ColomboAcousticDrumkit/snare-opaque-normal-mic-normal_shot2.flac",
                "ColomboAcousticDrumkit/snare-opaque*normal?shot*"),
    "Millo1": ("Millo-Drums_v.1/snare1.flac", "Millo-Drums_v.1/snare*.flac"),
    "BlackPearl": ("The Black Pearl 1.0/PearlSnare-Med.wav", "The Black Pearl 1.0/PearlSnare-[HMS]*.wav"),
    "Forzee": ("ForzeeStereo/Snare-2.wav", "ForzeeStereo/Snare-*.wav"),
}
THRESHOLDS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8)


class HeardRig(StandinRig):
    """The stand-in, keeping its last take's contacts (its takes carry none, as hardware's)."""

    def _simulate(self, plan, drum):
        self.last = super()._simulate(plan, drum)
        return self.last

    def contacts(self):
        _, _, _, result, start, _ = self.last
        t = np.array([h.time + self._hidden.latency - start for h in result.hits])
        a = np.array([self._hidden.gains[h.arm] for h in result.hits]) * self._acoustics.amplitude(
            [h.velocity for h in result.hits])
        kept = []
        for ti, ai in zip(t, a):
            if ai >= 0.2 * a.max() and (not kept or ti - kept[-1] >= 0.025):
                kept.append(float(ti))
        return np.array(kept), np.arange(len(kept)) > 0


def pick_threshold(cfg, hits, noise) -> float:
    """The ``min_prob`` with the best F1 on 40 scenes of the calibration strokes (shipped model)."""
    rng = np.random.default_rng(11)
    pre = int(round(C.HIT_PRE * SR))
    scenes = [drum_scene(hits, pre, noise, rng, SR) for _ in range(40)]
    best = (-1.0, 0.5)
    for q in THRESHOLDS:
        p = dataclasses.replace(cfg.onsets, min_prob=q)
        f1 = C.drum_figures(scenes, SR, p, default_model()).f1
        best = max(best, (f1, q))
    return best[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=6, help="test scenes per condition and drum")
    ap.add_argument("--takes", type=int, default=40, help="soft-arm rig takes per drum")
    ap.add_argument("--only", nargs="*", help="drums to run (default all)")
    ap.add_argument("--seed", type=int, default=0, help="the calibration's seed (plans, scenes, fine-tuning)")
    args = ap.parse_args(argv)
    if not KIT.is_dir():
        print("bench_onsets_calibrate: hydrogen-drumkits is not installed")
        return 2
    import torch

    torch.set_num_threads(1)
    t0 = time.time()
    names = [d for d in DRUMS if not args.only or d in args.only]
    total = {m: L.Tally() for m in ("shipped", "threshold", "calibrated")}
    total_rev = {m: L.Tally() for m in total}
    rig_total = {m: np.zeros(5, int) for m in total}
    print(f"bench_onsets_calibrate: {len(names)} drums the shipped model has not heard; calibration on the stand-in "
          f"(16 soft + 4 loud strokes, 160 scenes, 6 epochs); test: the drum's other recordings, {args.scenes} scenes "
          f"x 3 s per condition ({', '.join(S.LOSO_CONDITIONS)}), {len(S.NUISANCES)} clips without strokes, and "
          f"{args.takes} soft-arm takes on the rig; F1 at +-20 ms", flush=True)
    rows = []
    for k, name in enumerate(names):
        sound, glob = DRUMS[name]
        cfg = load_config(ROOT / "configs" / "standin.yaml", ["standin.seed=2", f"standin.sound={KIT / sound}"])
        tc = time.process_time()
        cal = C.calibrate_onsets(HeardRig(cfg, seed=0), cfg, seed=args.seed)
        cpu = time.process_time() - tc
        hits, noise, *_ = C.record_strokes(HeardRig(cfg, seed=0), cfg,
                                           C.onset_calibration_plans(cfg, C.stiff_arm(cfg), seed=args.seed))
        q = pick_threshold(cfg, hits, noise)
        others = tuple(s for s in S.load_samples(SR, globs=(glob,)) if s.name != Path(sound).name)
        detectors = {"shipped": (cfg.onsets, default_model()),
                     "threshold": (dataclasses.replace(cfg.onsets, min_prob=q), default_model()),
                     "calibrated": (cfg.onsets, cal.model)}
        tallies = {m: L.Tally() for m in detectors}
        reverb = {m: L.Tally() for m in detectors}
        nuis = {m: 0 for m in detectors}
        for cond in S.LOSO_CONDITIONS:
            for i in range(args.scenes):
                sc = S.make_source_scene(3000 + 100 * k + 10 * S.LOSO_CONDITIONS.index(cond) + i, others, cond, SR)
                for m, (p, model) in detectors.items():
                    est = detect_onsets(sc.audio, SR, p, model=model).times
                    tallies[m].add(sc, est)
                    if cond == "reverb":
                        reverb[m].add(sc, est)
        for kind in S.NUISANCES:
            clip = S.make_nuisance(4000 + k, kind, SR)
            for m, (p, model) in detectors.items():
                nuis[m] += len(detect_onsets(clip, SR, p, model=model))
        rig = HeardRig(cfg, seed=123)
        rng = np.random.default_rng(5)
        arm = cfg.arm("left")
        rig_t = {m: np.zeros(5, int) for m in detectors}   # onsets, matched, rebounds, found, detected
        for _ in range(args.takes):
            take = rig.perform(C.calibration_plan(cfg, "left", rng.uniform(5.0, 8.0), rng.uniform(*arm.A_range)))
            truth, reb = rig.contacts()
            for m, (p, model) in detectors.items():
                est = detect_onsets(take.audio, take.sr, p, model=model).times
                mt = match_times(truth, est, 0.02)
                found = np.zeros(len(truth), dtype=bool)
                found[[i for i, _ in mt.pairs]] = True
                rig_t[m] += [len(truth), found.sum(), reb.sum(), found[reb].sum(), len(est)]
        for m in detectors:
            total[m].merge(tallies[m])
            total_rev[m].merge(reverb[m])
            rig_total[m] += rig_t[m]
            rows.append((name, m, tallies[m], reverb[m], nuis[m], rig_t[m]))
        print(f"  {name}: calibrated on {cal.heard} strokes ({cal.bounced} bounced) in {cpu:.1f} CPU s; "
              f"min_prob picked for the threshold detector: {q}; its own check scenes: rebounds "
              f"{cal.before.rebound_recall:.3f} -> {cal.after.rebound_recall:.3f}, F1 {cal.before.f1:.3f} -> "
              f"{cal.after.f1:.3f}, extra {cal.before.extra} -> {cal.after.extra} ({time.time() - t0:.0f} s)", flush=True)
    print()
    head = (f"  {'drum':11s} {'detector':10s} {'F1':>6s} {'reverb':>6s} {'prim':>6s} {'rebnd':>6s} "
            + " ".join(f"{b:>8s}" for b in L.BIN_NAMES) + f" {'extra':>6s} {'nuis':>5s}   rig: {'F1':>5s} {'rebnd':>6s} {'extra':>5s}")
    print("  scenes of the drum's other recordings (all five conditions) | soft-arm takes on the rig")
    print(head)

    def line(name, m, t, rev, nuis, r):
        return (f"  {name:11s} {m:10s} {t.f1:6.3f} {rev.f1:6.3f} {L._r(t.prim):6.3f} {L._r(t.reb):6.3f} "
                + " ".join(f"{(b[0] / b[1] if b[1] else float('nan')):8.2f}" for b in t.bins)
                + f" {t.n_est - t.tp:6d} {nuis:5d}   rig: {2 * r[1] / max(1, r[0] + r[4]):5.3f} "
                  f"{r[3] / max(1, r[2]):6.3f} {r[4] - r[1]:5d}")

    for row in rows:
        print(line(*row))
    for m in total:
        print(line("all", m, total[m], total_rev[m], sum(row[4] for row in rows if row[1] == m), rig_total[m]))
    print(f"  ({time.time() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
