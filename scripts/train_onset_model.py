"""Train the onset model (``src/zrob_imrl/audio/onset_model.npz``) from recorded snare hits.

Scenes come from ``benchmarks/onset_scenes.make_training_scene``: hits of Debian's
``hydrogen-drumkits`` that the onset benchmark does *not* use and the snares of three
soundfonts (Red Zeppelin from ``avldrums.lv2-soundfont``, FluidR3 GM, TimGM6mb; rendered
by fluidsynth), placed as single, double and triple strokes under noise, whine and
reverb.  The script refuses to run if a training hit is a benchmark hit, by name or by
its waveform.  Every envelope peak over
``onsets.candidate_threshold`` in them is a candidate; a candidate is a stroke's if it
lies from 12 ms before to 30 ms after a true onset (the nearest such onset to its
window's centre, +8 ms), and it then also learns that onset's offset.  The network
(3 temporal convolutions over the 16-band patch, then 64 units with the scalars) is
trained with binary cross-entropy plus a smooth-L1 offset loss, Adam, cosine schedule.

    apt-get install hydrogen-drumkits fluidsynth fluid-soundfont-gm timgm6mb-soundfont avldrums.lv2-soundfont
    python scripts/train_onset_model.py [--scenes 3200] [--epochs 15] [--out FILE]
    OMP_NUM_THREADS=1 python scripts/train_onset_model.py --workers 1     # the shipped model

About 6 minutes on 2 cores.  Deterministic for a given seed and thread count: the shipped
model is the second command's (recipe 7, feature version 1, seed 0, one thread).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import onset_scenes  # noqa: E402

from zrob_imrl.audio import onset_model as M  # noqa: E402
from zrob_imrl.audio import onset_tuning as tuning  # noqa: E402
from zrob_imrl.audio.onset_tuning import OFFSET_SCALE, labels  # noqa: E402
from zrob_imrl.audio import onsets as O  # noqa: E402
from zrob_imrl.config import OnsetConfig  # noqa: E402

SR = 44100
RECIPE = 10  # onset_scenes.make_training_scene's recipe (the shipped model's since 2026-12-24)
FEATURES = 4  # the feature version the model reads (onset_model.LAYOUTS)
MIN_PROB = 0.3  # the decision threshold stored with the model (--min-prob; docs/onsets.md, rule 13)
MEMBERS = 1  # networks of successive seeds in the model (--members; their mean)


def candidates(y: np.ndarray, p: OnsetConfig, version: int = FEATURES, before: int = M.BEFORE):
    """The candidate frames of one take and their features (of ``version``, patches reaching
    ``before`` frames back), exactly as ``detect_onsets`` makes them, except that a
    scene in digital silence is read as it is: every shipped model was trained so, and the
    detector hears such a take over a noise floor (``onsets.with_noise_floor``)."""
    env, P, bg, n_fft, hop = O.onset_envelope(y, SR, p)
    idx, _, _, f = O.candidates(len(y), env, P, bg, n_fft, hop, p, version, y=y, sr=SR, before=before)
    return idx, hop, f


def scene_block(job: tuple[range, int, int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    seeds, recipe, version, before = job
    p = OnsetConfig()
    X, S, Y, D = [], [], [], []
    for seed in seeds:
        y, truth = onset_scenes.make_training_scene(seed, SR, recipe=recipe)
        idx, hop, f = candidates(y, p, version, before)
        if f is None:
            continue
        lab, off = labels(idx * hop / SR, truth)
        X.append(f.patch), S.append(f.scalars), Y.append(lab), D.append(off)
    return np.concatenate(X), np.concatenate(S), np.concatenate(Y), np.concatenate(D)


def build(n: int, workers: int, recipe: int = RECIPE, version: int = FEATURES, before: int = M.BEFORE):
    blocks = [(range(a, min(n, a + 100)), recipe, version, before) for a in range(0, n, 100)]
    if workers <= 1:
        parts = [scene_block(b) for b in blocks]
    else:
        with ProcessPoolExecutor(workers) as ex:
            parts = list(ex.map(scene_block, blocks))
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(4))


def select(X: np.ndarray, S: np.ndarray, version: int) -> tuple[np.ndarray, np.ndarray]:
    """The patch channels and scalars a model of feature ``version`` reads (the leading ones: of
    features of that version, or of version 1's for any version)."""
    channels, n_scalars = M.LAYOUTS[version]
    if X.shape[1] < channels or S.shape[1] < n_scalars:
        raise ValueError(f"features of {X.shape[1]} channels and {S.shape[1]} scalars hold no version-{version} "
                         f"features ({channels} and {n_scalars}): make them with that version")
    return np.ascontiguousarray(X[:, :channels]), np.ascontiguousarray(S[:, :n_scalars])


def train(X, S, Y, D, epochs: int, seed: int, hidden: int = tuning.HIDDEN, units: int = tuning.UNITS):
    import torch

    torch.manual_seed(seed)
    patch_scale = float(X.std()) + 1e-3
    s_mean, s_std = S.mean(0), S.std(0) + 1e-3
    Xt = torch.tensor(X / patch_scale)
    St = torch.tensor((S - s_mean) / s_std)
    Yt, Dt = torch.tensor(Y), torch.tensor(D / OFFSET_SCALE)
    net = tuning.make_net(X.shape[1], X.shape[2], S.shape[1], hidden, units)
    tuning.fit(net, Xt, St, Yt, Dt, epochs, log=lambda line: print(line, flush=True))
    return tuning.net_weights(net), patch_scale, s_mean, s_std


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=3200)
    ap.add_argument("--epochs", type=int, default=15)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--members", type=int, default=MEMBERS, metavar="K",
                    help="networks trained with seeds SEED .. SEED+K-1 on the same candidates, one model (their mean)")
    ap.add_argument("--recipe", type=int, default=RECIPE, help="onset_scenes.make_training_scene's recipe")
    ap.add_argument("--features", type=int, default=FEATURES, choices=sorted(M.LAYOUTS), help="feature version")
    ap.add_argument("--before", type=int, default=M.BEFORE, metavar="FRAMES",
                    help="how far back the patch reaches (default %(default)s, 70 ms; 48: 140 ms, docs/onsets.md rule 19)")
    ap.add_argument("--hidden", type=int, default=tuning.HIDDEN, help="channels of the three convolutions")
    ap.add_argument("--units", type=int, default=tuning.UNITS, help="units of the dense layer")
    ap.add_argument("--min-prob", type=float, default=MIN_PROB,
                    help="the decision threshold stored with the model (onsets.min_prob empty uses it)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", type=Path, default=ROOT / "src" / "zrob_imrl" / "audio" / M.MODEL_FILE)
    args = ap.parse_args(argv)
    if args.members < 1:
        print(f"train_onset_model: --members must be at least 1, got {args.members}")
        return 2
    if not 0.0 < args.min_prob < 1.0:
        print(f"train_onset_model: --min-prob must lie between 0 and 1, got {args.min_prob}")
        return 2
    if not 1 <= args.before <= M.MAX_BEFORE:
        print(f"train_onset_model: --before must lie between 1 and {M.MAX_BEFORE} frames, got {args.before}")
        return 2
    if not onset_scenes.KITS.is_dir():
        print("train_onset_model: the hydrogen-drumkits samples are not installed (apt-get install hydrogen-drumkits)")
        return 2
    hits = onset_scenes.training_samples(SR)
    if not onset_scenes.soundfonts_available():
        print("train_onset_model: fluidsynth or a soundfont is missing; training on the hydrogen-drumkits hits only "
              "(apt-get install fluidsynth fluid-soundfont-gm timgm6mb-soundfont avldrums.lv2-soundfont)")
    bench = onset_scenes.load_samples(SR)
    shared = sorted({s.name for s in hits} & {b.name for b in bench}
                    | {f"{s.name} = {b.name}" for s in hits for b in bench if onset_scenes._same_recording(s.audio, b.audio)})
    if shared:
        print(f"train_onset_model: training hits overlap the benchmark's: {shared}")
        return 2
    t0 = time.time()
    print(f"train_onset_model: {args.scenes} scenes of 3 s from {len(hits)} hits "
          f"(none of the benchmark's {len(bench)}), {args.workers} workers", flush=True)
    X, S, Y, D = build(args.scenes, args.workers, args.recipe, args.features, args.before)
    X, S = select(X, S, args.features)
    print(f"  {len(Y)} candidates, {int(Y.sum())} of them strokes' ({time.time() - t0:.0f} s)", flush=True)
    models, n = [], 0
    for seed in range(args.seed, args.seed + args.members):
        weights, patch_scale, s_mean, s_std = train(X, S, Y, D, args.epochs, seed, args.hidden, args.units)
        n += sum(v.size for v in weights.values())
        models.append(M.OnsetModel(tuning.model_weights(
            weights, patch_scale, s_mean, s_std, args.features, args.before, recipe=args.recipe, scenes=args.scenes,
            epochs=args.epochs, seed=seed, min_prob=np.float64(args.min_prob),
            training_hits=np.array(sorted(s.name for s in hits)))))
    model = models[0] if len(models) == 1 else M.OnsetModel.combine(models)
    model.save(args.out)
    print(f"train_onset_model: wrote {args.out} ({n} weights) in {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
