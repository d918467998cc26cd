"""Benchmark: onset detection on drums the detector has never heard (leave one source out);
and on the benchmark's recorded snares against librosa's plain pipeline (``--shipped``).

**Leave one source out** (the default, issue 17): the recorded snares of every
``onset_scenes.SOURCES`` (a drum kit of ``hydrogen-drumkits``, or the FluidR3 soundfont
rendered by fluidsynth) are a source.  For each source the onset model is trained, the
way ``scripts/train_onset_model.py`` does but on fewer scenes, on every *other* source,
then tested on scenes of the one left out: clean, white noise, motor whine, room reverb,
servo clicks just before the hits (``onset_scenes.make_source_scene``), and on clips of
silence, noise, whine and clicks alone (in digital silence and over a quiet noise floor).  It prints F1 at +-20 ms per source and
condition, primary and rebound recall, rebound recall by the rebound's level against the
other strokes' tail in its first 20 ms, the median timing error, detections on the clips
without strokes and the CPU time per second of audio, with the targets and PASS/FAIL.

    nice -n 10 python benchmarks/bench_onsets.py [--train-scenes 60] [--epochs 4] [--test-scenes 4]

``--calibrate`` also runs ``zrob calibrate --onsets`` for each fold: the stand-in rig plays one
recording of the drum left out, the fold's model (which has not heard it) is fine-tuned on
it, and both models are scored on the same drum's other recordings
(``onsets_loso.calibration_split``); with ``--calibration-layers all`` the stand-in plays
the drum's odd velocity layers as a rig's drum sounds at each loudness (``one``: only the
middle of them) and both are scored on its even layers (``onsets_loso.layered_split``).
``--only A B --save a.pkl`` beside ``--only C D --save
b.pkl`` runs the folds in two processes; ``--merge a.pkl b.pkl`` reports them as one run.
``--across-seeds s2.pkl s3.pkl ...`` reports the runs of one recipe saved with several training
seeds (``--seed S --save sS.pkl``): each seed's figures and, over the seeds, each target's mean,
SD, 95 % interval and a t-test against it (a recipe's figure on drums never heard is a spread
over its training seeds).
``--models DIR`` keeps each fold's trained model there and reads it back when the same fold
is asked for again, so a rerun that changes only the calibration (``--calibration-seed``,
``--calibration-swells``, ``--calibration-layers``) or the scoring trains nothing.

**Shipped model** (``--shipped``): scenes come from ``onset_scenes.py`` (Debian's ``hydrogen-drumkits`` samples placed as
single, double and triple strokes).  For each condition it reports F1 at +-20 ms and
+-50 ms (mir_eval), the median and 90th percentile absolute timing error of the
matched onsets, and the compute time per second of 44.1 kHz audio, for

- ``learned``: ``zrob_imrl.detect_onsets`` with the default config (``method:
  learned``: the onset model, trained on other recordings than these,
  ``scripts/train_onset_model.py``);
- ``rules``: the same with ``onsets.method: rules`` (hand-set peak picking);
- ``plain``: ``librosa.effects.percussive`` then ``librosa.onset.onset_detect``
  with default settings, times from ``frames_to_time``.

    apt-get install hydrogen-drumkits; pip install mir_eval
    python benchmarks/bench_onsets.py --shipped [--scenes 20] [--duration 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from onset_scenes import CONDITIONS, available, make_scene  # noqa: E402


def plain(y: np.ndarray, sr: int) -> np.ndarray:
    import librosa

    p = librosa.effects.percussive(y)
    return librosa.frames_to_time(librosa.onset.onset_detect(y=p, sr=sr), sr=sr)


def default(y: np.ndarray, sr: int) -> np.ndarray:
    from zrob_imrl.audio.onsets import detect_onsets

    return detect_onsets(y, sr).times


def rules(y: np.ndarray, sr: int) -> np.ndarray:
    from zrob_imrl.audio.onsets import detect_onsets
    from zrob_imrl.config import OnsetConfig

    return detect_onsets(y, sr, OnsetConfig(method="rules")).times


def score(ref: np.ndarray, est: np.ndarray) -> tuple[float, float, list[float]]:
    import mir_eval

    f20 = mir_eval.onset.f_measure(ref, est, window=0.02)[0]
    f50 = mir_eval.onset.f_measure(ref, est, window=0.05)[0]
    pairs = mir_eval.util.match_events(ref, est, 0.02)
    return f20, f50, [abs(ref[i] - est[j]) for i, j in pairs]


def parser() -> argparse.ArgumentParser:
    """The benchmark's options (``onsets_patch_pair.py`` takes its settings from the same defaults)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shipped", action="store_true", help="the shipped model on the benchmark kits, against librosa")
    ap.add_argument("--scenes", type=int, default=20, help="--shipped: scenes per condition")
    ap.add_argument("--model", default="", metavar="MODEL",
                    help="--shipped or --fresh: score this onset model (onsets.model: a shipped model's name or a file), train none")
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--train-scenes", type=int, default=60, help="training scenes per source")
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--test-scenes", type=int, default=4, help="test scenes per source and condition")
    ap.add_argument("--recipe", type=int, default=None, help="training scenes' recipe (default: the training script's)")
    ap.add_argument("--features", type=int, default=None, help="feature version (default: the training script's)")
    ap.add_argument("--before", type=int, default=None, metavar="FRAMES",
                    help="how far back the fold models' patch reaches (default: onset_model.BEFORE, 24 frames; "
                         "48: 140 ms, docs/onsets.md rule 19)")
    ap.add_argument("--threshold", type=float, default=None, metavar="Q",
                    help="the fold models' onsets.min_prob for the main table (default: the training script's, "
                         "MIN_PROB: the shipped model's)")
    ap.add_argument("--min-prob", type=float, nargs="*", default=None,
                    help="also score these onsets.min_prob with the same fold models")
    ap.add_argument("--only", nargs="*", default=None, help="leave out only these sources")
    ap.add_argument("--exclude", nargs="*", default=None, help="sources used for nothing, neither training nor tests")
    ap.add_argument("--hidden", type=int, default=None, help="the network's convolution channels (default: the training script's)")
    ap.add_argument("--units", type=int, default=None, help="the network's dense units (default: the training script's)")
    ap.add_argument("--extra-drums", action="store_true",
                    help="every fold also trains on the installed soundfonts' snares that are not a source (never tested)")
    ap.add_argument("--seed", type=int, default=0, metavar="S",
                    help="the fold models' training seed (their initial weights and batch order; the scenes stay)")
    ap.add_argument("--ensemble", type=int, default=1, metavar="K",
                    help="each fold's detector: K models of training seeds S..S+K-1, probabilities averaged")
    ap.add_argument("--calibrate", action="store_true",
                    help="also calibrate each fold's model on the drum left out (zrob calibrate --onsets on the "
                         "stand-in rig, one recording) and score both on the drum's other recordings")
    ap.add_argument("--calibration-seed", type=int, default=0,
                    help="--calibrate: the calibration's seed (its plans, scenes and fine-tuning order)")
    ap.add_argument("--calibration-layers", choices=("one", "all"), default=None,
                    help="--calibrate: the stand-in plays the drum's odd velocity layers (all, softest first; "
                         "or one: the middle of them) and both models are scored on its even ones "
                         "(onsets_loso.layered_split); default: its middle head stroke, scored on the others")
    ap.add_argument("--calibration-by-level", action="store_true",
                    help="--calibrate: each stroke of the calibration's scenes is a recording of about its "
                         "loudness (calibrate.BY_LEVEL; onset_tuning.drum_scene's by_level)")
    ap.add_argument("--fresh", action="store_true",
                    help="instead of leaving one source out: the model trained on every source, tested on the "
                         "drums no source holds (onset_scenes.FRESH), which no decision was made on")
    ap.add_argument("--calibration-swells", type=float, default=None, metavar="F",
                    help="--calibrate: the fraction of the calibration scenes' strokes with swelling tails "
                         "(calibrate.SWELLS; 0: the scenes as before the swells)")
    ap.add_argument("--click-gate", type=float, default=None, metavar="DB",
                    help="drop detections whose signal 6-26 ms on is more than -DB dB under their attack and "
                         "no more than --click-gate-over dB over the signal 30-10 ms before (a click's)")
    ap.add_argument("--click-gate-over", type=float, default=3.0, metavar="DB",
                    help="the click gate's second test (default 3; inf: the attack test alone)")
    ap.add_argument("--workers", type=int, default=2, help="processes making the training scenes' candidates")
    ap.add_argument("--models", metavar="DIR",
                    help="keep each fold's trained model in DIR and read it from there when the same fold "
                         "(sources, recipe, features, sizes, seed) is asked for again: a rerun that changes only "
                         "the calibration or the scoring trains nothing")
    ap.add_argument("--save", metavar="FILE", help="also save the folds' tallies (a pickle) for --merge")
    ap.add_argument("--merge", nargs="+", metavar="FILE",
                    help="report the folds saved by several runs (--save) together, e.g. the sources split "
                         "between two processes with --only; trains nothing")
    ap.add_argument("--across-seeds", nargs="+", metavar="FILE",
                    help="the runs saved (--save) of one recipe with several training seeds: each seed's figures, "
                         "then each target's mean, SD, 95 %% interval and t-test over the seeds; trains nothing")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.across_seeds:
        from onsets_loso import across_seeds

        return across_seeds(args.across_seeds)
    if args.merge:
        from onsets_loso import merge

        return merge(args.merge)
    if not args.shipped:
        from onsets_loso import main as loso_main

        return loso_main(args)
    if not available():
        print("bench_onsets: the hydrogen-drumkits samples are not installed "
              "(apt-get install hydrogen-drumkits)")
        return 2
    learned = default
    if args.model:
        from zrob_imrl.audio.onsets import detect_onsets
        from zrob_imrl.config import OnsetConfig

        chosen = OnsetConfig(model=args.model)

        def learned(y: np.ndarray, sr: int) -> np.ndarray:
            return detect_onsets(y, sr, chosen).times
    methods = {"learned": learned, "rules": rules, "plain": plain}
    for f in methods.values():  # warm-up: imports, caches, numba
        f(make_scene(0, "clean", duration=1.0).audio, 44100)
    print(f"bench_onsets: {args.scenes} scenes x {args.duration:.0f} s per condition, 44.1 kHz; "
          "F1 by mir_eval; timing error of onsets matched at +-20 ms")
    print(f"  {'condition':10s} {'method':7s} {'F1@20ms':>8} {'F1@50ms':>8} {'med err':>8} {'p90 err':>8} {'ms per s':>9}")
    speed: dict[str, list[float]] = {m: [] for m in methods}
    allf: dict[str, list[float]] = {m: [] for m in methods}
    allerr: dict[str, list[float]] = {m: [] for m in methods}
    for cond in CONDITIONS:
        scenes = [make_scene(1000 + i, cond, duration=args.duration) for i in range(args.scenes)]
        for name, fn in methods.items():
            f20s, f50s, errs, per_s = [], [], [], []
            for sc in scenes:
                t = time.perf_counter()
                est = fn(sc.audio, sc.sr)
                per_s.append((time.perf_counter() - t) / args.duration * 1e3)
                f20, f50, e = score(sc.onsets, np.asarray(est))
                f20s.append(f20)
                f50s.append(f50)
                errs += e
            e = np.array(errs) * 1e3 if errs else np.array([np.nan])
            speed[name] += per_s
            allf[name] += f20s
            allerr[name] += list(e)
            print(f"  {cond:10s} {name:7s} {np.mean(f20s):8.3f} {np.mean(f50s):8.3f} {np.median(e):6.2f}ms "
                  f"{np.percentile(e, 90):6.2f}ms {np.median(per_s):7.2f}ms")
    med = {m: float(np.median(v)) for m, v in speed.items()}
    for name in methods:
        print(f"  all        {name:7s} F1@20ms {np.mean(allf[name]):.3f}, median error {np.nanmedian(allerr[name]):.2f} ms, "
              f"{med[name]:.2f} ms per s of audio")
    print(f"  speed-up vs plain: learned {med['plain'] / med['learned']:.1f}x, rules {med['plain'] / med['rules']:.1f}x "
          "(median time per second of audio)")
    ok = np.mean(allf["learned"]) >= 0.95 and np.nanmedian(allerr["learned"]) <= 3.0 and med["learned"] <= 10.0 \
        and med["plain"] / med["learned"] >= 5.0
    print(f"  targets for the default (F1 >= 0.95, median error <= 3 ms, <= 10 ms per s, >= 5x): {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
