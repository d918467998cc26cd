"""Leave-one-source-out figures of the onset model (``bench_onsets.py``'s default table).

For every source of ``onset_scenes.SOURCES``: train the onset model as
``scripts/train_onset_model.py`` does (same features, labels, network and loss) on
scenes of every other source, detect on scenes of the one left out, score.  The training
candidates of each source are computed once and shared by the folds.
"""

from __future__ import annotations

import contextlib
import io
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from unittest import mock

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import onset_scenes as S  # noqa: E402
import train_onset_model as T  # noqa: E402

from zrob_imrl.audio import onset_model as M  # noqa: E402
from zrob_imrl.audio.onsets import detect_onsets  # noqa: E402
from zrob_imrl.config import OnsetConfig  # noqa: E402

SR = 44100
# rebound level against the tail in its first 20 ms: the bins' upper edges (dB)
BINS = (-5.0, 0.0, 5.0, 10.0, np.inf)
BIN_NAMES = ("< -5 dB", "-5..0", "0..+5", "+5..+10", "> +10 dB")
TARGETS = {"f1": 0.95, "rebound": 0.9, "reverb": 0.9, "nuisance": 0, "ms_per_s": 10.0, "median_ms": 1.0}


def source_block(job: tuple[str, range, int, int, int]):
    """Training candidates (patch, scalars, labels, offsets; features of ``version`` reaching
    ``before`` frames back) of ``seeds`` scenes of one source."""
    name, seeds, recipe, version, before = job
    samples = S.drum_samples(name, SR)
    p = OnsetConfig()
    X, Sc, Y, D = [], [], [], []
    for seed in seeds:
        y, truth = S.make_training_scene(seed, SR, samples=samples, recipe=recipe)
        idx, hop, f = T.candidates(y, p, version, before)
        if f is None:
            continue
        lab, off = T.labels(idx * hop / SR, truth)
        X.append(f.patch), Sc.append(f.scalars), Y.append(lab), D.append(off)
    return name, tuple(np.concatenate(v) for v in (X, Sc, Y, D))


def fold_model(blocks: dict, left_out: str, epochs: int, version: int, seed: int = 0,
               hidden: int | None = None, units: int | None = None, before: int = M.BEFORE) -> M.OnsetModel:
    """The onset model (reading feature ``version``) trained on every source's candidates but ``left_out``'s."""
    parts = [b for name, b in blocks.items() if name != left_out]
    X, Sc, Y, D = (np.concatenate([p[k] for p in parts]) for k in range(4))
    X, Sc = T.select(X, Sc, version)
    import torch

    # one thread: on a shared, loaded machine two threads of small matrix products wait
    # for each other more than they gain
    torch.set_num_threads(1)
    with contextlib.redirect_stdout(io.StringIO()):
        weights, patch_scale, s_mean, s_std = T.train(X, Sc, Y, D, epochs, seed, hidden or T.tuning.HIDDEN,
                                                       units or T.tuning.UNITS)
    return M.OnsetModel(T.tuning.model_weights(weights, patch_scale, s_mean, s_std, version, before))


def stroke_group(name: str, instruments: dict[str, str] | None = None) -> str:
    """Which drum a recording is: its instrument in the kit's ``drumkit.xml`` (``instruments``,
    file name -> instrument, ``onset_scenes.kit_instruments``), or else the file's stem without a
    trailing take number or velocity word (``Snare-3.wav`` and ``Snare-0.wav`` one drum)."""
    import re

    if instruments and name in instruments:
        return instruments[name]
    stem = Path(name).stem
    return re.sub(r"[-_ ]*(\d+|Hardest|Hard|Medium|Med|Softest|Soft)$", "", stem)


def calibration_split(samples: tuple, instruments: dict[str, str] | None = None) -> tuple:
    """The recording the stand-in rig plays for ``--calibrate``, and the recordings both fold
    models are scored on: the same drum's other head strokes (``stroke_group``).

    A user calibrates on the drum the arms will play, struck as they strike it (on the head,
    not the rim), so the test is that drum's other recordings (other takes and velocity
    layers), not the source's other drums; a drum recorded once is tested on other scenes of
    that recording. The drum is the one with the most head strokes (file names without
    "rim"; the first by name on a tie), the recording its middle head stroke by name, so the
    choice does not depend on the sound."""
    groups: dict[str, list] = {}
    for s in sorted(samples, key=lambda s: s.name):
        groups.setdefault(stroke_group(s.name, instruments), []).append(s)
    heads = {g: [s for s in v if "rim" not in s.name.lower()] for g, v in groups.items()}
    if not any(heads.values()):
        heads = groups
    drum = max(sorted(heads), key=lambda g: len(heads[g]))
    chosen = heads[drum][len(heads[drum]) // 2]
    rest = tuple(s for s in heads[drum] if s is not chosen)
    return chosen, rest or (chosen,)


def layered_split(samples: tuple, instruments: dict[str, str] | None = None,
                  velocities: dict[str, float] | None = None, layers: str = "all") -> tuple:
    """``--calibration-layers``: the recordings the stand-in plays as the drum's velocity
    layers, and the recordings both fold models are scored on.

    The drum is :func:`calibration_split`'s; its head strokes in the order of their layers'
    lowest velocity in the kit's ``drumkit.xml`` (``velocities``; by name where it has none).
    The stand-in plays the 1st, 3rd, 5th, ... (softest first: ``standin.sound`` with several
    files, a hit plays the layer of its speed), or with ``layers="one"`` only the middle one of
    those; the test is on the 2nd, 4th, ... either way, so the two calibrations are scored on
    the same recordings, none of which either heard (nor one of them at another gain). A drum
    recorded once is calibrated and tested on its one recording, as :func:`calibration_split`
    does."""
    chosen, rest = calibration_split(samples, instruments)
    heads = sorted({s.name: s for s in (chosen, *rest)}.values(),
                   key=lambda s: ((velocities or {}).get(s.name, float("inf")), s.name))
    if len(heads) < 2:
        return tuple(heads), tuple(heads)
    played = tuple(heads[0::2])
    # a test recording that is a played one at another gain (BJA Pacific's SN_02-04) would be heard
    tested = tuple(t for t in heads[1::2] if not any(S._same_recording(t.audio, p.audio, SR) for p in played))
    return (played if layers == "all" else (played[len(played) // 2],)), tested or tuple(heads[1::2])


def calibrate_fold(model: M.OnsetModel, layers: tuple, seed: int = 0):
    """``zrob calibrate --onsets`` with its defaults on the stand-in rig (hidden seed 2, as
    ``bench_onsets_calibrate.py``) playing the recordings ``layers`` (one, or a drum's velocity
    layers, softest first), starting from the fold's ``model`` (which has not heard the drum);
    the calibration (``.model`` the fine-tuned model)."""
    import tempfile

    import soundfile as sf

    from zrob_imrl import calibrate as C
    from zrob_imrl.config import load_config
    from zrob_imrl.standin import StandinRig

    with tempfile.TemporaryDirectory() as tmp:
        paths = [Path(tmp) / f"hit{i}.wav" for i in range(len(layers))]
        for path, s in zip(paths, layers):
            sf.write(path, s.audio, SR, subtype="FLOAT")
        sound = ",".join(str(p) for p in paths)
        cfg = load_config(ROOT / "configs" / "standin.yaml", ["standin.seed=2", f"standin.sound={sound}"])
        return C.calibrate_onsets(StandinRig(cfg, seed=0), cfg, seed=seed, base=model)


#: ``--click-gate DB [--click-gate-over DB]``: drop detections whose waveform is a click's
#: (:func:`not_clicks`), or None
CLICK_GATE: float | None = None
CLICK_GATE_OVER = 3.0


def detect_with(model: M.OnsetModel, y: np.ndarray, p: OnsetConfig | None = None) -> tuple[np.ndarray, float]:
    """Onset times by ``detect_onsets`` (default config, or ``p``) with ``model`` in place of the
    shipped one (and the click gate, ``CLICK_GATE``), and the CPU time it took (s, this thread)."""
    with mock.patch.object(M, "default_model", lambda: model):
        t = time.thread_time()
        times = detect_onsets(y, SR, p).times
        if CLICK_GATE is not None:
            times = times[not_clicks(y, times, CLICK_GATE, CLICK_GATE_OVER)]
        return times, time.thread_time() - t


def not_clicks(y: np.ndarray, times: np.ndarray, below_db: float, over_db: float = 3.0) -> np.ndarray:
    """Which detections are not a click's: a servo click rings out in under a millisecond
    (``servo_click``), a stroke rings for tens.  A detection is a click when the RMS of the
    signal 6-26 ms after it is more than ``-below_db`` dB under the highest 1 ms RMS from 2 ms
    before to 3 ms after it (strokes measured: -12 dB at the lowest, a click alone in silence:
    silence) and no more than ``over_db`` dB over the signal 30-10 ms before it (a click's tail
    is the background it stood out of; a stroke's, also a rebound's on a tail, rings above it).
    ``over_db=inf`` is the first form, the attack test alone, which a quiet click over a noise
    floor passes (docs/onsets.md)."""
    ms = SR // 1000
    keep = np.ones(len(times), dtype=bool)
    for k, t in enumerate(times):
        s = int(round(t * SR))
        attack = y[max(0, s - 2 * ms): s + 3 * ms].astype(np.float64)
        tail = y[s + 6 * ms: s + 26 * ms].astype(np.float64)
        before = y[max(0, s - 30 * ms): max(0, s - 10 * ms)].astype(np.float64)
        if len(attack) < ms or len(tail) == 0:
            continue
        peak = float(np.sqrt(np.convolve(attack ** 2, np.ones(ms) / ms, "valid").max()))
        rest = float(np.sqrt(np.mean(tail ** 2)))
        click = 20.0 * np.log10((rest + 1e-12) / (peak + 1e-12)) < below_db
        if len(before):
            click &= 20.0 * np.log10((rest + 1e-12) / (float(np.sqrt(np.mean(before ** 2))) + 1e-12)) <= over_db
        keep[k] = not click
    return keep


# an unmatched detection's delay after the last true onset before it (s): the bins' upper
# edges, for where the extra onsets come from (a stroke's attack, its tail, the gaps)
EXTRA_BINS = (0.025, 0.050, 0.100, 0.200, np.inf)
EXTRA_NAMES = ("0-25 ms", "25-50", "50-100", "100-200", "later or none")


def match(ref: np.ndarray, est: np.ndarray, window: float = 0.02) -> tuple[np.ndarray, list[float], np.ndarray]:
    """Per true onset: found at +-``window``; the matched pairs' absolute errors (s); and the
    unmatched detections' times."""
    from zrob_imrl.reward import match_times

    m = match_times(ref, est, window)
    found = np.zeros(len(ref), dtype=bool)
    for i, _ in m.pairs:
        found[i] = True
    return found, list(np.abs(m.errors[found])), np.asarray(est, dtype=float)[list(m.extra)]


def extra_delays(ref: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """Each unmatched detection's delay after the last true onset at or before it (inf if none)."""
    ref = np.sort(np.asarray(ref, dtype=float))
    k = np.searchsorted(ref, extra, side="right") - 1
    return np.where(k >= 0, extra - ref[np.maximum(k, 0)], np.inf) if len(ref) else np.full(len(extra), np.inf)


class Tally:
    """Counts over scenes: true onsets, detections, matches; rebounds and their tail levels."""

    def __init__(self):
        self.n_ref = self.n_est = self.tp = 0
        self.prim = [0, 0]
        self.reb = [0, 0]
        self.bins = np.zeros((len(BINS), 2), dtype=int)
        self.errs: list[float] = []
        self.extra = np.zeros(len(EXTRA_BINS), dtype=int)

    def add(self, sc: S.SourceScene, est: np.ndarray) -> None:
        found, errs, extra = match(sc.onsets, est)
        np.add.at(self.extra, np.searchsorted(EXTRA_BINS, extra_delays(sc.onsets, extra)), 1)
        self.n_ref += len(sc.onsets)
        self.n_est += len(est)
        self.tp += int(found.sum())
        self.errs += errs
        self.prim[0] += int(found[~sc.rebound].sum())
        self.prim[1] += int((~sc.rebound).sum())
        self.reb[0] += int(found[sc.rebound].sum())
        self.reb[1] += int(sc.rebound.sum())
        b = np.searchsorted(BINS, sc.tail_db[sc.rebound])
        np.add.at(self.bins, (b, 0), found[sc.rebound].astype(int))
        np.add.at(self.bins, (b, 1), 1)

    def merge(self, other: "Tally") -> None:
        self.n_ref += other.n_ref
        self.n_est += other.n_est
        self.tp += other.tp
        self.errs += other.errs
        for a, b in ((self.prim, other.prim), (self.reb, other.reb)):
            a[0] += b[0]
            a[1] += b[1]
        self.bins += other.bins
        self.extra += other.extra

    @property
    def f1(self) -> float:
        return 2 * self.tp / max(1, self.n_ref + self.n_est)


def _r(a: list[int] | np.ndarray) -> float:
    return a[0] / a[1] if a[1] else float("nan")


def fold_seeds(args) -> range:
    """The training seeds of a fold's models: ``--seed S`` and, with ``--ensemble K``, the K from it."""
    first = getattr(args, "seed", 0) or 0
    return range(first, first + max(1, getattr(args, "ensemble", 1)))


def model_key(left_out: str, drums: list[str], args, recipe: int, version: int, seed: int) -> str:
    """A fold model's file name in ``--models DIR``: what it was trained on and how, hashed
    (the training is deterministic for these, so a file of this name is that model)."""
    import hashlib

    what = (left_out, sorted(drums), recipe, version, args.train_scenes, args.epochs, args.hidden, args.units, seed)
    if before_of(args) != M.BEFORE:  # the files of the shipped look-back keep the names they had
        what += (before_of(args),)
    what = repr(what)
    return f"{left_out}-{hashlib.sha256(what.encode()).hexdigest()[:12]}.npz"


def cached_fold_model(blocks, name: str, args, version: int, seed: int, key: str | None) -> M.OnsetModel:
    """:func:`fold_model`, read from ``--models DIR`` if it was trained there before, written there if not."""
    path = Path(args.models) / key if getattr(args, "models", None) and key else None
    if path is not None and path.exists():
        return M.OnsetModel.load(path)
    model = fold_model(blocks(), name, args.epochs, version, seed=seed, hidden=args.hidden, units=args.units,
                       before=before_of(args))
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        model.save(path)
    return model


def _fold(name: str, blocks, args, version: int, installed: list[str], calibrating: bool,
          thresholds: tuple, keys: list[str] | None = None, given: M.OnsetModel | None = None) -> dict:
    """One source left out: train its fold model (and calibrate it, ``--calibrate``), detect on
    the source's test scenes and clips; the tallies, as plain objects (what ``--save`` keeps).
    ``blocks``: every source's training candidates, or a function that makes them (called only
    when a fold model is not in ``--models DIR``); ``keys``: the fold models' file names there;
    ``given``: score this model instead of training one (``--fresh``: the shipped model)."""
    k = installed.index(name)  # the source's own test scenes, whichever others are left out too
    get = blocks if callable(blocks) else (lambda: blocks)
    models = [given] if given is not None else [cached_fold_model(get, name, args, version, j, keys[i] if keys else None)
                                                for i, j in enumerate(fold_seeds(args))]
    model = models[0] if len(models) == 1 else M.OnsetModel.combine(models)
    samples = S.source_samples(name, SR)
    out = {"name": name, "per": {}, "per_cal": {}, "cpu": [], "cpu_cal": [], "heard": "",
           "nuis": {kind: 0 for kind in S.NUISANCES}, "nuis_cal": {kind: 0 for kind in S.NUISANCES},
           "others": {q: ({}, 0) for q in thresholds}}
    cal = None
    layers = getattr(args, "calibration_layers", None)

    def split(samples) -> tuple[tuple, tuple]:  # (the recordings the stand-in plays, the tested ones)
        if layers:
            return layered_split(samples, S.kit_instruments(name), S.kit_velocities(name), layers)
        chosen, rest = calibration_split(samples, S.kit_instruments(name))
        return (chosen,), rest

    if given is not None and getattr(args, "calibrate", False):
        # the same test scenes as the calibrated run's: the drum's other recordings
        samples = split(samples)[1]
    if calibrating:
        from types import SimpleNamespace

        from zrob_imrl.errors import ZRobError

        from zrob_imrl import calibrate as C

        chosen, samples = split(samples)
        if getattr(args, "calibration_by_level", False):
            C.BY_LEVEL = True
        if getattr(args, "calibration_swells", None) is not None:
            C.SWELLS = float(args.calibration_swells)
        what = ", ".join(c.name for c in chosen)
        try:
            cal = calibrate_fold(model, chosen, seed=getattr(args, "calibration_seed", 0))
            out["heard"] = (f"{name}: {what}, {cal.heard} of {cal.takes} strokes heard ({cal.bounced} "
                            f"bounced), check scenes F1 {cal.before.f1:.3f} -> {cal.after.f1:.3f}")
        except ZRobError as exc:
            # what a user gets: the one-line refusal, and the detector as it was
            cal = SimpleNamespace(model=model)
            out["heard"] = f"{name}: {what}, REFUSED ({exc}); scored uncalibrated"
    # the main table's threshold (``--threshold``); a given model (``--fresh --model``) at its own
    main = None if given is not None else OnsetConfig(min_prob=threshold_of(args))
    for cond in S.LOSO_CONDITIONS:
        tally = out["per"].setdefault((name, cond), Tally())
        for i in range(args.test_scenes):
            sc = S.make_source_scene(1000 + 100 * k + i, samples, cond, SR, args.duration)
            est, dt = detect_with(model, sc.audio, main)
            out["cpu"].append(dt / args.duration * 1e3)
            tally.add(sc, est)
            if cal is not None:
                est, dt = detect_with(cal.model, sc.audio, main)
                out["cpu_cal"].append(dt / args.duration * 1e3)
                out["per_cal"].setdefault((name, cond), Tally()).add(sc, est)
            for q in thresholds:
                out["others"][q][0].setdefault((name, cond), Tally()).add(
                    sc, detect_with(model, sc.audio, OnsetConfig(min_prob=q))[0])
    for kind in S.NUISANCES:
        clip = S.make_nuisance(2000 + k, kind, SR, args.duration)
        out["nuis"][kind] += len(detect_with(model, clip, main)[0])
        if cal is not None:
            out["nuis_cal"][kind] += len(detect_with(cal.model, clip, main)[0])
        for q in thresholds:
            op, n = out["others"][q]
            out["others"][q] = (op, n + len(detect_with(model, clip, OnsetConfig(min_prob=q))[0]))
    return out


def before_of(args) -> int:
    """The fold models' look-back (``--before``; default ``onset_model.BEFORE``)."""
    before = getattr(args, "before", None)
    return M.BEFORE if before is None else before


def threshold_of(args) -> float:
    """The fold models' ``onsets.min_prob`` for the main table: ``--threshold``, or the training
    script's (``MIN_PROB``: the shipped model's own; fold models record none)."""
    q = getattr(args, "threshold", None)
    return T.MIN_PROB if q is None else q


def _refuse(why: str) -> int:
    """The benchmark's one line for a request it cannot do, and its exit status 2."""
    print(f"bench_onsets: {why}")
    return 2


def _score_given(args, left_out: list[str], installed: list[str]) -> int:
    """``--fresh --model M``: M (a shipped model's name or a file) on the drums no source holds,
    the scenes and clips ``--fresh`` scores its own model and the shipped one on; trains nothing."""
    from zrob_imrl.audio.onset_model import model_for
    from zrob_imrl.errors import ZRobError

    if getattr(args, "calibrate", False) or getattr(args, "ensemble", 1) > 1 or args.min_prob:
        return _refuse("--fresh --model scores the model as given; leave out --calibrate, --ensemble and --min-prob")
    try:
        given = model_for(args.model)
    except ZRobError as exc:
        return _refuse(str(exc))
    print(f"bench_onsets: the model {args.model}, tested on {', '.join(left_out)} (no source); test: "
          f"{args.test_scenes} scenes x {args.duration:.0f} s per condition, {len(S.NUISANCES)} clips without "
          "strokes; F1 at +-20 ms", flush=True)
    # the feature version is the given model's own (``_fold`` reads it only to train one)
    results = {name: _fold(name, None, args, T.FEATURES, installed, False, (), None, given=given)
               for name in left_out}
    return summarize(results, left_out, False, ())


def main(args) -> int:
    global CLICK_GATE, CLICK_GATE_OVER
    CLICK_GATE = getattr(args, "click_gate", None)
    CLICK_GATE_OVER = getattr(args, "click_gate_over", 3.0)
    # a source left out of everything (--exclude) keeps the others' seeds: they come from
    # the source's place among all installed ones
    installed = S.sources(SR)
    names = [n for n in installed if n not in (getattr(args, "exclude", None) or [])]
    if not names:
        return _refuse("no drum samples installed (apt-get install hydrogen-drumkits)")
    left_out = names if not args.only else [n for n in names if n in args.only]
    if getattr(args, "fresh", False):
        # the drums no source holds: each "fold" trains on every source and leaves none out;
        # their scenes' seeds come after every installed source's
        left_out = [n for n in S.FRESH if S.source_samples(n, SR)]
        if not left_out:
            return _refuse("--fresh: none of the drums of onset_scenes.FRESH is installed")
        installed = installed + left_out
    calibrating = getattr(args, "calibrate", False)
    if getattr(args, "model", ""):
        return _score_given(args, left_out, installed) if getattr(args, "fresh", False) else _refuse(
            "--model scores a given model with --shipped or --fresh; leaving a source out trains its own")
    if calibrating and getattr(args, "ensemble", 1) > 1:
        return _refuse("--calibrate fine-tunes one fold model; it cannot be used with --ensemble")
    if calibrating and args.min_prob:
        return _refuse("--calibrate scores the default threshold only; leave out --min-prob")
    if not 0.0 < threshold_of(args) < 1.0 or any(not 0.0 < q < 1.0 for q in args.min_prob or []):
        return _refuse("--threshold and --min-prob are probabilities between 0 and 1")
    if not 1 <= before_of(args) <= M.MAX_BEFORE:
        return _refuse(f"--before is a number of frames from 1 to {M.MAX_BEFORE}")
    recipe = args.recipe if args.recipe is not None else T.RECIPE
    version = args.features if args.features is not None else T.FEATURES
    t0 = time.time()
    # drums every fold trains on and none is tested on (--extra-drums); their scenes' seeds
    # come after every source's, installed or not
    extra = S.extra_drums(SR) if getattr(args, "extra_drums", False) else []
    drums = names + extra
    seed0 = {n: installed.index(n) for n in names} | {n: len(S.SOURCES) + j for j, n in enumerate(extra)}
    jobs = [(n, range(seed0[n] * 10000, seed0[n] * 10000 + args.train_scenes), recipe, version, before_of(args))
            for n in drums]
    keys = {n: [model_key(n, drums, args, recipe, version, j) for j in fold_seeds(args)] for n in left_out}
    made: dict = {}

    def blocks() -> dict:
        """Every source's training candidates, made once, when a fold model is first trained."""
        if not made:
            with ProcessPoolExecutor(max(1, args.workers)) as ex:
                made.update(ex.map(source_block, jobs))
        return made

    cached = bool(getattr(args, "models", None)) and all(
        (Path(args.models) / key).exists() for ks in keys.values() for key in ks)
    if not cached:
        blocks()
    n_cand = f"{sum(len(b[2]) for b in made.values())} candidates" if made else f"the fold models read from {args.models}"
    also = f"; every fold also trains on {', '.join(f'{n} {len(S.drum_samples(n))}' for n in extra)} hits" if extra else ""
    mode = (f"the model of every source, tested on {', '.join(left_out)} (no source)" if getattr(args, "fresh", False)
            else "leave one source out")
    print(f"bench_onsets: {mode}, {len(names)} sources ({', '.join(f'{n} {len(S.source_samples(n))}' for n in names)} hits{also}); "
          f"training: {args.train_scenes} scenes per source (recipe {recipe}, {n_cand}, {time.time() - t0:.0f} s), "
          f"{args.epochs} epochs, features v{version}{f' ({before_of(args)} frames back)' if before_of(args) != M.BEFORE else ''}, network {args.hidden or T.tuning.HIDDEN} channels / "
          f"{args.units or T.tuning.UNITS} units{f' x {args.ensemble} seeds' if getattr(args, 'ensemble', 1) > 1 else ''}{f', training seed {args.seed}' if getattr(args, 'seed', 0) else ''}; test: {args.test_scenes} scenes x {args.duration:.0f} s per source and condition, "
          f"{len(S.NUISANCES)} clips without strokes per source; F1 at +-20 ms, min_prob {threshold_of(args):g}"
          f"{f'; click gate at {CLICK_GATE:g} dB' if CLICK_GATE is not None else ''}"
          f"{f' and {CLICK_GATE_OVER:g} dB over the background' if CLICK_GATE is not None and CLICK_GATE_OVER < np.inf else ''}",
          flush=True)
    thresholds = tuple(args.min_prob or [])
    results: dict[str, dict] = {}
    for n_done, name in enumerate(left_out):
        results[name] = _fold(name, blocks, args, version, installed, calibrating, thresholds, keys[name])
        print(f"  fold {n_done + 1}/{len(left_out)} ({name} left out) done, {time.time() - t0:.0f} s", flush=True)
    if getattr(args, "save", None):
        import pickle

        with open(args.save, "wb") as f:
            pickle.dump({"results": results, "calibrating": calibrating, "thresholds": thresholds,
                         "threshold": threshold_of(args), "seed": getattr(args, "seed", 0) or 0,
                         "ensemble": max(1, getattr(args, "ensemble", 1) or 1)}, f)
        print(f"  the folds' tallies saved to {args.save} (bench_onsets.py --merge FILE ... reports several together)")
    code = summarize(results, [n for n in installed if n in results], calibrating, thresholds, threshold_of(args))
    if getattr(args, "fresh", False):
        # what a user has today on such a drum: the shipped model has heard none of its files either
        from zrob_imrl.audio.onset_model import default_model

        shipped = {name: _fold(name, blocks, args, version, installed, False, (), None, given=default_model())
                   for name in left_out}
        print("\n  THE SHIPPED MODEL (the default detector; its training hits hold none of these files), "
              "on the same scenes:")
        summarize(shipped, left_out, False, ())
    return code


def _load_saved(path: str) -> dict:
    import pickle

    with open(path, "rb") as f:
        saved = pickle.load(f)
    if not isinstance(saved, dict) or not isinstance(saved.get("results"), dict):
        raise TypeError("no folds' results in it")
    return saved


def merge(paths: list[str]) -> int:
    """``--merge``: one report of the folds saved by several runs (``--save``; e.g. the sources
    split between two processes with ``--only``), in the sources' order."""
    import pickle

    results: dict[str, dict] = {}
    kinds = set()
    for path in paths:
        try:
            saved = _load_saved(path)
            results.update(saved["results"])
            # runs saved before --threshold scored their main table at 0.5
            kinds.add((saved["calibrating"], saved["thresholds"], saved.get("threshold", M.DEFAULT_MIN_PROB)))
        except (OSError, pickle.UnpicklingError, EOFError, KeyError, TypeError) as exc:
            return _refuse(f"--merge: {path} is not a file that --save wrote ({type(exc).__name__}: {exc})")
    if len(kinds) != 1:
        return _refuse("--merge needs runs made alike (all with --calibrate or none, the same --threshold and --min-prob)")
    calibrating, thresholds, threshold = kinds.pop()
    order = [n for n in S.SOURCES if n in results] + sorted(n for n in results if n not in S.SOURCES)
    print(f"bench_onsets: {len(order)} folds merged from {len(paths)} runs")
    return summarize(results, order, calibrating, thresholds, threshold)


def run_totals(results: dict[str, dict]) -> dict[str, float]:
    """One run's figures over all its folds (the main table's, uncalibrated): F1, rebound recall,
    F1 under reverb, detections on clips without strokes, CPU ms per s of audio (median),
    median timing error (ms)."""
    total, rev, cpu, nuisance = Tally(), Tally(), [], 0
    for out in results.values():
        for (_, cond), t in out["per"].items():
            total.merge(t)
            if cond == "reverb":
                rev.merge(t)
        cpu += out["cpu"]
        nuisance += sum(out["nuis"].values())
    return {"f1": total.f1, "rebound": _r(total.reb), "reverb": rev.f1, "nuisance": nuisance,
            "ms_per_s": float(np.median(cpu)) if cpu else float("nan"),
            "median_ms": float(np.median(total.errs)) * 1e3 if total.errs else float("nan")}


def across_seeds(paths: list[str]) -> int:
    """``--across-seeds``: each file one whole run (``--save``) of the same recipe with another
    training seed; per seed its figures, then over the seeds each target's mean, SD, 95 %
    t-interval and a two-sided one-sample t-test against the target (what a recipe gives on
    drums it has never heard is a distribution over training seeds, not one seed's draw).
    Exit status 0 only if every mean meets its target."""
    import pickle

    from scipy import stats

    runs = []
    for path in paths:
        try:
            saved = _load_saved(path)
        except (OSError, EOFError, TypeError, AttributeError, ImportError, pickle.UnpicklingError) as exc:
            return _refuse(f"--across-seeds: {path} is not a file that --save wrote ({type(exc).__name__}: {exc})")
        runs.append((path, saved))
    kinds = {(frozenset(s["results"]), s.get("calibrating"), s.get("threshold", M.DEFAULT_MIN_PROB),
              s.get("ensemble", 1)) for _, s in runs}
    if len(kinds) != 1:
        return _refuse("--across-seeds needs whole runs made alike: the same sources left out, the same --threshold "
                       "and --ensemble, all with --calibrate or none (not runs split with --only)")
    seeds = [s.get("seed") for _, s in runs]
    if None not in seeds and len(set(seeds)) != len(seeds):
        return _refuse(f"--across-seeds: training seed given twice ({sorted(seeds)})")
    print(f"bench_onsets: {len(runs)} training seeds, {len(runs[0][1]['results'])} sources left out one at a time, "
          f"at min_prob {runs[0][1].get('threshold', M.DEFAULT_MIN_PROB)}")
    cols = (("f1", "F1"), ("rebound", "rebounds"), ("reverb", "reverb F1"), ("nuisance", "no-stroke"),
            ("ms_per_s", "ms/s"), ("median_ms", "med err"))
    print(f"  {'seed':>6s} " + " ".join(f"{c[1]:>10s}" for c in cols) + "  file")
    figures = []
    for (path, saved), seed in zip(runs, seeds):
        t = run_totals(saved["results"])
        figures.append(t)
        label = "?" if seed is None else str(seed)
        print(f"  {label:>6s} " + " ".join(f"{t[k]:10d}" if k == "nuisance" else f"{t[k]:10.4f}" for k, _ in cols)
              + f"  {path}")
    n = len(figures)
    print(f"\n  {'over the seeds':15s} {'mean':>8s} {'SD':>7s} {'95 % interval':>17s} {'target':>8s} "
          f"{'met by':>7s} {'t':>7s} {'p':>7s}")
    ok = True
    for key, label, sign in (("f1", "F1 at +-20 ms", 1), ("rebound", "rebound recall", 1),
                             ("reverb", "F1 under reverb", 1), ("nuisance", "no-stroke dets", -1),
                             ("ms_per_s", "CPU ms per s", -1), ("median_ms", "median err, ms", -1)):
        v = np.array([f[key] for f in figures], dtype=float)
        target = float(TARGETS[key])
        mean = float(v.mean())
        met = int(np.sum(v >= target) if sign > 0 else np.sum(v <= target))
        ok &= mean >= target if sign > 0 else mean <= target
        if n >= 2 and v.std(ddof=1) > 0:
            sd = float(v.std(ddof=1))
            half = float(stats.t.ppf(0.975, n - 1)) * sd / np.sqrt(n)
            res = stats.ttest_1samp(v, target)
            tail = f"[{mean - half:.4f}, {mean + half:.4f}] {target:8g} {met:3d}/{n:<3d} {res.statistic:7.2f} {res.pvalue:7.3f}"
        else:
            sd = float(v.std(ddof=1)) if n >= 2 else float("nan")
            tail = f"{'-':>17s} {target:8g} {met:3d}/{n:<3d} {'-':>7s} {'-':>7s}"
        print(f"  {label:15s} {mean:8.4f} {sd:7.4f} {tail}")
    print("  (a two-sided one-sample t-test of the seeds' figures against the target: a mean on the wrong "
          "side of it with p < 0.05 is a recipe that misses it; p >= 0.05, the seeds cannot tell)")
    return 0 if ok else 1


def summarize(results: dict[str, dict], left_out: list[str], calibrating: bool, thresholds: tuple,
              threshold: float = M.DEFAULT_MIN_PROB) -> int:
    """The report of the folds' tallies (``_fold``'s), merged in ``left_out``'s order; the main
    table's were detected at ``threshold``, the others' at ``thresholds``."""
    per: dict[tuple[str, str], Tally] = {}
    nuis: dict[str, int] = {k: 0 for k in S.NUISANCES}
    nuis_fold: dict[str, int] = {}  # the same per source left out
    cpu: list[float] = []
    # other decision thresholds, scored with the same fold models (one line each at the end):
    # per threshold, tallies by (source, condition) and detections without strokes by source
    others: dict[float, tuple[dict, dict]] = {q: ({}, {}) for q in thresholds}
    # --calibrate: the calibrated fold models' tallies on the same scenes, and what each
    # calibration heard
    per_cal: dict[tuple[str, str], Tally] = {}
    nuis_cal: dict[str, int] = {k: 0 for k in S.NUISANCES}
    cpu_cal: list[float] = []
    heard: list[str] = []
    for name in left_out:
        out = results[name]
        per.update(out["per"])
        per_cal.update(out["per_cal"])
        cpu += out["cpu"]
        cpu_cal += out["cpu_cal"]
        for kind in S.NUISANCES:
            nuis[kind] += out["nuis"][kind]
            nuis_cal[kind] += out["nuis_cal"][kind]
        nuis_fold[name] = sum(out["nuis"].values())
        if out["heard"]:
            heard.append(out["heard"])
        for q, (op, on) in others.items():
            op.update(out["others"][q][0])
            on[name] = out["others"][q][1]
    if calibrating:
        print("\n  calibrations (zrob calibrate --onsets defaults, stand-in hidden seed 2, the fold's model as base; "
              "every source scored on the same drum's other head strokes):")
        for line in heard:
            print(f"    {line}")
        print("\n  WITHOUT calibration (the fold model):")
        report(per, nuis, cpu, left_out)
        print("\n  CALIBRATED on the drum left out (the fold model fine-tuned by zrob calibrate --onsets):")
        return report(per_cal, nuis_cal, cpu_cal, left_out)
    code = report(per, nuis, cpu, left_out)
    for q, (op, on) in others.items():
        total, rev = Tally(), Tally()
        for (name, cond), t in op.items():
            total.merge(t)
            if cond == "reverb":
                rev.merge(t)
        print(f"  min_prob {q}: F1 {total.f1:.3f}, rebound recall {_r(total.reb):.3f}, primaries {_r(total.prim):.3f}, "
              f"F1 under reverb {rev.f1:.3f}, detections without strokes {sum(on.values())}, bins "
              + " ".join(f"{b[0] / max(1, b[1]):.2f}" for b in total.bins))
    if others:
        held_out({threshold: (per, nuis_fold), **others}, left_out, threshold)
    return code


def held_out(by_q: dict[float, tuple[dict, dict]], names: list[str], q0: float = M.DEFAULT_MIN_PROB) -> Tally:
    """Each source scored at the threshold that the *other* sources' folds give the best F1
    (ties: the one nearest the default), so that no source's own scenes choose its threshold.
    ``by_q``: threshold -> (tallies by (source, condition), detections without strokes by
    source).  Prints one line; returns the merged tally."""

    def f1_without(name: str, q: float) -> float:
        t = Tally()
        for (n, _), x in by_q[q][0].items():
            if n != name:
                t.merge(x)
        return t.f1

    total, rev, nuisance, chosen = Tally(), Tally(), 0, {}
    for name in names:
        q = max(sorted(by_q), key=lambda q: (f1_without(name, q), -abs(q - q0)))
        chosen[name] = q
        for (n, cond), x in by_q[q][0].items():
            if n == name:
                total.merge(x)
                if cond == "reverb":
                    rev.merge(x)
        nuisance += by_q[q][1].get(name, 0)
    print(f"  min_prob chosen for each source on the other sources' folds "
          f"({', '.join(f'{n} {q:g}' for n, q in chosen.items())}): F1 {total.f1:.3f}, rebound recall "
          f"{_r(total.reb):.3f}, primaries {_r(total.prim):.3f}, F1 under reverb {rev.f1:.3f}, "
          f"detections without strokes {nuisance}")
    return total


def report(per: dict, nuis: dict, cpu: list[float], names: list[str]) -> int:
    conds = S.LOSO_CONDITIONS
    print(f"\n  F1 at +-20 ms, each source left out of training:")
    print(f"  {'source':15s} " + " ".join(f"{c:>9s}" for c in conds) + f" {'all':>7s} {'rebounds':>9s}")
    by_cond = {c: Tally() for c in conds}
    total = Tally()
    for name in names:
        row = Tally()
        for c in conds:
            row.merge(per[(name, c)])
            by_cond[c].merge(per[(name, c)])
        total.merge(row)
        print(f"  {name:15s} " + " ".join(f"{per[(name, c)].f1:9.3f}" for c in conds)
              + f" {row.f1:7.3f} {_r(row.reb):9.3f}")
    print(f"  {'all':15s} " + " ".join(f"{by_cond[c].f1:9.3f}" for c in conds) + f" {total.f1:7.3f} {_r(total.reb):9.3f}")
    print(f"  onsets {total.n_ref} ({total.reb[1]} rebounds), detected {total.n_est}, matched {total.tp}; "
          f"primaries found {_r(total.prim):.3f}, rebounds found {_r(total.reb):.3f}")
    print("  rebounds found, by their level against the tail in their first 20 ms:")
    print("    " + "  ".join(f"{n}: {b[0] / b[1] if b[1] else float('nan'):.2f} ({b[0]}/{b[1]})"
                             for n, b in zip(BIN_NAMES, total.bins)))
    print("  unmatched detections, by their delay after the last true onset before them:")
    print("    " + "  ".join(f"{n}: {v}" for n, v in zip(EXTRA_NAMES, total.extra)))
    for name in names:
        row = Tally()
        for c in conds:
            row.merge(per[(name, c)])
        print(f"    {name:15s} " + "  ".join(f"{v:4d}" for v in row.extra))
    print("  detections on clips without strokes: " + ", ".join(f"{k} {v}" for k, v in nuis.items()))
    med_err = float(np.median(total.errs)) * 1e3 if total.errs else float("nan")
    ms = float(np.median(cpu))
    rows = [("F1 at +-20 ms", total.f1, f">= {TARGETS['f1']}", total.f1 >= TARGETS["f1"]),
            ("rebound recall", _r(total.reb), f">= {TARGETS['rebound']}", _r(total.reb) >= TARGETS["rebound"]),
            ("F1 under reverb", by_cond["reverb"].f1, f">= {TARGETS['reverb']}", by_cond["reverb"].f1 >= TARGETS["reverb"]),
            ("detections on clips without strokes", sum(nuis.values()), "0", sum(nuis.values()) == 0),
            ("CPU ms per s of audio (median)", ms, f"<= {TARGETS['ms_per_s']}", ms <= TARGETS["ms_per_s"]),
            ("median timing error, ms", med_err, f"<= {TARGETS['median_ms']}", med_err <= TARGETS["median_ms"])]
    print(f"\n  {'target (sources left out)':42s} {'value':>8s} {'target':>8s}")
    for label, value, target, ok in rows:
        v = f"{value:8.3f}" if isinstance(value, float) else f"{value:8d}"
        print(f"  {label:42s} {v} {target:>8s} {'PASS' if ok else 'FAIL'}")
    return 0 if all(r[3] for r in rows) else 1
