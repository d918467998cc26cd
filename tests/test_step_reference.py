"""The learning problem does not change with speed-ups: takes, onsets, observations, rewards.

``tests/data/step_reference.json`` was written by this file (``python
tests/test_step_reference.py --write``) with the code *before* issue 19's speed-ups
(the plain path).  It holds, for seeded simulated takes of several patterns and
actions with timing jitter and parameter noise on, the SHA-256 of every take's audio,
the onsets of both detection methods (times and strengths, exact float values), the
observation and the extrinsic reward.  The current code must give the same: the audio
and the onset times bit for bit, the strengths, observations and rewards to float32's
last bit (NumPy's float32 powers and logarithms can differ there between CPUs with
and without AVX-512).

The compiled path of onset detection (``audio/kernels.py``, the default) is also run
against the plain numpy/scipy path (``detect_onsets(..., plain=True)``) on simulated
takes and on recorded snares, and each kernel against the form it replaces.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import require_system

from zrob_imrl import load_config
from zrob_imrl.audio.onsets import Onsets, detect_onsets
from zrob_imrl.config import OnsetConfig
from zrob_imrl.env import DrumEnv

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
REFERENCE = ROOT / "tests" / "data" / "step_reference.json"
#: (MIDI file, config overrides, seed): 4 takes each, with the actions below
CASES = [
    ("straight_eighths.mid", [], 0),
    ("syncopated.mid", ["sim.jitter=0.004", "sim.param_noise=0.05"], 3),
    ("triplets.mid", ["sim.jitter=0.002", "sim.param_noise=0.1"], 11),
    ("waltz_3_4.mid", ["sim.param_noise=0.05", "acoustics.noise_level=0.01"], 2),
]
ACTIONS = [[0.0, 0.0, 0.0, 0.0], [0.9, -0.8, 0.3, 0.7], [-1.0, 1.0, -0.6, -0.2], [0.4, 0.4, -0.9, 1.0]]
#: the reference was made with the onset model shipped then, kept by this name since the
#: shipped one changed (``onset_model.SHIPPED``); the tests below run the newest
DETECTOR = "onsets.model=shipped:1"


def steps() -> list[dict]:
    """What the current code makes of the reference takes (same layout as the file)."""
    out = []
    for midi, overrides, seed in CASES:
        cfg = load_config(overrides=[DETECTOR, *overrides, f"seed={seed}"])
        env = DrumEnv(cfg, midi=ROOT / "midi" / midi)
        env.reset()
        for a in ACTIONS:
            obs, r, _, _, info = env.step(np.array(a, np.float32))
            take = info["take"]
            rules = detect_onsets(take.audio, take.sr, cfg.onsets.__class__(
                **{**cfg.onsets.__dict__, "method": "rules"}))
            out.append({
                "midi": midi, "action": a,
                "audio_sha256": hashlib.sha256(np.ascontiguousarray(take.audio).tobytes()).hexdigest(),
                "times": info["onsets"].times.tolist(), "strengths": info["onsets"].strengths.tolist(),
                "rules_times": rules.times.tolist(), "rules_strengths": rules.strengths.tolist(),
                "obs": obs.astype(float).tolist(), "r_ext": float(r),
            })
        env.close()
    return out


@pytest.fixture(scope="module")
def now() -> list[dict]:
    return steps()


def test_reference_covers_onsets_of_every_kind():
    ref = json.loads(REFERENCE.read_text())
    assert len(ref) == len(CASES) * len(ACTIONS)
    assert sum(len(x["times"]) for x in ref) > 50 and all(len(x["times"]) for x in ref)


@pytest.mark.parametrize("i", range(len(CASES) * len(ACTIONS)))
def test_takes_onsets_observations_and_rewards_equal_the_plain_path(now, i):
    ref = json.loads(REFERENCE.read_text())[i]
    got = now[i]
    assert got["audio_sha256"] == ref["audio_sha256"]  # the same take
    for key in ("times", "rules_times"):
        assert got[key] == ref[key], key  # exactly: float lists compare bit for bit
    # The strengths (and what is made of them) go through float32 powers and logarithms,
    # which NumPy computes with SVML's code on a CPU with AVX-512 and with its own without:
    # seen on 2026-12-22, a machine without AVX-512 differed from the file in the last bit
    # of some strengths, with the same code.  On one machine the compiled path equals the
    # plain one bit for bit (the tests below).
    for key in ("strengths", "rules_strengths", "obs", "r_ext"):
        np.testing.assert_allclose(got[key], ref[key], rtol=1e-6, atol=0, err_msg=key)


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/test_step_reference.py --write   (only with the plain path checked out)")
    REFERENCE.write_text(json.dumps(steps(), indent=1) + "\n")
    print(f"wrote {REFERENCE}")


def test_fast_pieces_equal_their_plain_forms_on_the_same_audio():
    """The pieces behind the speed-ups against the plain computations they replace."""
    import scipy.ndimage as ndi

    from zrob_imrl.audio import onsets as O

    cfg = load_config(overrides=["sim.jitter=0.004", "sim.param_noise=0.05"])
    env = DrumEnv(cfg, midi=ROOT / "midi" / "syncopated.mid")
    take = env.step(np.array([0.5, -0.5, 0.2, 0.9], np.float32))[4]["take"]
    y, sr, p = take.audio, take.sr, cfg.onsets
    n = len(y)
    # the whole take's high-passed envelope, as the timing step made it before
    plain = ndi.maximum_filter1d(np.abs(np.diff(y, prepend=y[:1])), max(1, int(round(0.0005 * sr))),
                                 mode="nearest")
    w = O._waveform(y, sr)
    rng = np.random.default_rng(0)
    spans = [(0, 30), (0, n), (n - 40, n), (-50, 100), (n - 100, n + 50), (5, 6), (1, 23)]
    spans += [(int(a), int(a) + int(rng.integers(1, 600))) for a in rng.integers(0, n, 200)]
    for a, b in spans:
        assert np.array_equal(w.hp(a, b), plain[max(0, a):min(n, b)]), (a, b)
    # a take's fine flux peaks in one batch, and one by one
    o = O.detect_onsets(y, sr, p)
    centres = np.round(o.times * sr).astype(int)
    fine_spans = [(max(0, c - 265), min(n, c + 265)) for c in centres] + [(0, 10), (n - 5, n)]
    assert O._fine_peaks(w, fine_spans, p) == [O._fine_peak(w, a, b, p) for a, b in fine_spans]
    # window maxima as one gather, and as the loop over candidates
    e = O.onset_envelope(y, sr, p)
    idx = np.array([0, 3, len(e.env) - 2, len(e.env) - 1, 100])
    assert np.array_equal(O._window_max(e.power, idx, p.lag + 2),
                          np.stack([e.power[:, i:i + p.lag + 2].max(axis=1) for i in idx], axis=1))
    env.close()


def _bits(o: Onsets) -> tuple:
    return o.times.dtype, o.times.tobytes(), o.strengths.dtype, o.strengths.tobytes()


def _both_paths_agree(y: np.ndarray, sr: int, p: OnsetConfig) -> int:
    """Asserts the compiled and the plain path give the same onsets, bit for bit; their number."""
    fast, plain = detect_onsets(y, sr, p), detect_onsets(y, sr, p, plain=True)
    assert _bits(fast) == _bits(plain)
    return len(fast)


METHODS = pytest.mark.parametrize("method", ["learned", "rules"])


@METHODS
def test_compiled_path_equals_the_plain_path_on_simulated_takes(method):
    found = 0
    for midi, overrides, seed in CASES:
        cfg = load_config(overrides=[*overrides, f"seed={seed + 100}", f"onsets.method={method}"])
        env = DrumEnv(cfg, midi=ROOT / "midi" / midi)
        env.reset()
        for a in ACTIONS[1:]:
            take = env.step(np.array(a, np.float32))[4]["take"]
            found += _both_paths_agree(take.audio, take.sr, cfg.onsets)
        env.close()
    assert found > 40  # takes with onsets of every kind, not silence


@METHODS
def test_compiled_path_equals_the_plain_path_on_recorded_snares(method):
    """Debian's hydrogen-drumkits snares: the benchmark's scenes (clean, white noise, motor
    whine, reverb), every recorded hit alone under noise at three levels and at other
    sample rates, and signals shorter than a frame."""
    onset_scenes = pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    p = OnsetConfig(method=method)
    found = 0
    for cond in onset_scenes.CONDITIONS:
        sc = onset_scenes.make_scene(7100, cond, duration=2.0)
        found += _both_paths_agree(sc.audio, sc.sr, p)
    rng = np.random.default_rng(5)
    for sr in (44100, 22050, 48000):
        samples = onset_scenes.load_samples(sr)
        y = np.zeros(int(sr * (0.3 * len(samples) + 0.5)), np.float32)
        for i, smp in enumerate(samples):
            start = int((0.1 + 0.3 * i) * sr)
            y[start:start + len(smp.audio)] += rng.uniform(0.05, 0.8) * smp.audio
        for noise in (0.0, 0.003, 0.03):
            found += _both_paths_agree(y + (noise * rng.standard_normal(len(y))).astype(np.float32), sr, p)
    smp = onset_scenes.load_samples()[0].audio
    for n in (300, 1100, 2000, 4100):  # shorter than the frame, about one frame, a few
        _both_paths_agree(smp[:n], 44100, p)
    _both_paths_agree(np.zeros(5000, np.float32), 44100, p)
    assert found > 150


def test_each_kernel_equals_the_form_it_replaces():
    """The compiled kernels against numpy and scipy on a take's spectrogram, at widths,
    lengths (odd and even) and batch sizes the detector does not use by default."""
    import scipy.ndimage as ndi

    from zrob_imrl.audio import kernels as K
    from zrob_imrl.audio import onset_model as M
    from zrob_imrl.audio import onsets as O

    cfg = load_config(overrides=["sim.jitter=0.004", "acoustics.noise_level=0.01"])
    env = DrumEnv(cfg, midi=ROOT / "midi" / "syncopated.mid")
    take = env.step(np.array([0.2, 0.5, -0.4, 0.6], np.float32))[4]["take"]
    env.close()
    y, sr, p = take.audio, take.sr, cfg.onsets
    n_fft, hop, fb, window = O._frame_setup(sr, p.frame, p.hop, p.n_mels, p.fmin, p.fmax)
    S = O._mel_power(y, n_fft, hop, fb, window, plain=True)
    assert np.array_equal(O._mel_power(y, n_fft, hop, fb, window), S)
    for X in (S, S[:, 1:], S[:7, :40], S[:, :1]):
        assert np.array_equal(K.row_median(X), np.median(X, axis=1, keepdims=True))
        for width in (1, 2, 3, 4, 53, 54, X.shape[1] + 9):
            assert np.array_equal(K.running_min(X, width), ndi.minimum_filter1d(X, width, axis=1, mode="nearest"))
    L = 10.0 * np.log10(S + 1e-7)
    for lag in (1, 2, 5):
        assert np.array_equal(O._flux(L, lag, p.top), O._flux(L, lag, p.top, plain=True))
        assert np.array_equal(O._flux(L[:9], lag, 0.3), O._flux(L[:9], lag, 0.3, plain=True))
    e, plain = O.onset_envelope(y, sr, p), O.onset_envelope(y, sr, p, plain=True)
    for a, b in zip(e, plain):
        assert np.array_equal(a, b)
    idx = np.array([0, 3, len(e.env) - 2, len(e.env) - 1, 100])
    for x in (e.power, e.power.sum(axis=0)):
        assert np.array_equal(O._window_max(x, idx, p.lag + 2), O._window_max(x, idx, p.lag + 2, plain=True))
    # the onset model on every batch size up to a take's candidates, and on shuffled ones
    model = M.default_model()
    f = O.candidates(len(y), e.env, e.power, e.background, e.n_fft, e.hop, p, model.version, y=y, sr=sr)[3]
    order = np.random.default_rng(0).permutation(len(f.patch))
    batches = [M.Features(f.patch[:m], f.scalars[:m]) for m in range(1, len(f.patch) + 1)]
    batches.append(M.Features(f.patch[order], f.scalars[order]))
    for batch in batches:
        for a, b in zip(model.predict(batch), model.predict(batch, plain=True)):
            assert a.dtype == b.dtype and np.array_equal(a, b), len(batch.patch)
    # the attack search's high-passed envelope near the ends and across the take
    w, wp = O._waveform(y, sr), O._waveform(y, sr, plain=True)
    for a, b in [(0, 30), (0, len(y)), (len(y) - 40, len(y)), (-50, 100), (len(y) - 100, len(y) + 50), (5, 6),
                 (9, 9), (300, 200), (20000, 20530)]:
        assert np.array_equal(w.hp(a, b), wp.hp(a, b)), (a, b)
    rng = np.random.default_rng(1)
    for a in rng.integers(-100, len(y), 300):
        b = int(a) + int(rng.integers(0, 900))
        for contrast in (0.0, 6.0, 15.0, 30.0):
            assert O._attack(w, int(a), b, contrast) == O._attack(wp, int(a), b, contrast), (a, b, contrast)



def _simulated_takes(cases: int, seed_offset: int):
    """The takes of two actions on each of the first ``cases`` CASES, seeded ``seed + seed_offset``."""
    for midi, overrides, seed in CASES[:cases]:
        cfg = load_config(overrides=[*overrides, f"seed={seed + seed_offset}"])
        env = DrumEnv(cfg, midi=ROOT / "midi" / midi)
        env.reset()
        for a in ACTIONS[1:3]:
            yield env.step(np.array(a, np.float32))[4]["take"], cfg.onsets
        env.close()


def _hits_in_a_row(onset_scenes, sr: int) -> np.ndarray:
    """Every recorded benchmark hit at ``sr``, 0.3 s apart, at half its level."""
    smp = onset_scenes.load_samples(sr)
    y = np.zeros(int(sr * (0.3 * len(smp) + 0.7)), np.float32)
    for i, s in enumerate(smp):
        start = int((0.1 + 0.3 * i) * sr)
        y[start:start + len(s.audio)] += 0.5 * s.audio
    return y


def _deviation_agrees(y: np.ndarray, sr: int, p: OnsetConfig, rng: np.random.Generator) -> int:
    """Asserts ``kernels.phase_deviation_mel`` gives its numpy form's bits (``deviation_db``,
    ``plain=True``) on ``y``'s spectra for masks of needed frames: the candidates' patches, every
    frame (runs longer than the kernel's chunk of frames), a random third, runs that start at
    the first, second and third frame (the frames without two before them), one frame at the end,
    none; the number of frames compared."""
    from zrob_imrl.audio import onset_model as M
    from zrob_imrl.audio import onsets as O

    (env, _, _, _, _), kept = O._envelope(y, sr, p, deviation=True)
    n = len(env)
    masks = [M.patch_frames(O._peaks(env, 1, p.candidate_threshold), n), np.ones(n, bool), rng.random(n) < 0.3]
    for first in (0, 1, 2):
        m = np.zeros(n, bool)
        m[first:first + 70] = True
        masks.append(m)
    masks += [np.arange(n) == n - 1, np.zeros(n, bool)]
    compared = 0
    for need in masks:
        fast, plain = O.deviation_db(kept, need), O.deviation_db(kept, need, plain=True)
        assert fast.dtype == plain.dtype == np.float32
        assert np.array_equal(fast.view(np.uint32), plain.view(np.uint32)), int(need.sum())
        compared += int(need.sum())
    return compared


def test_the_compiled_phase_deviation_equals_its_numpy_form():
    """Feature version 4's deviation (the shipped model's): on simulated takes, and on recorded
    snares (the benchmark's scenes, every hit alone at 44.1, 22.05 and 48 kHz, whose spectra
    have other numbers of bins)."""
    rng = np.random.default_rng(6)
    compared = sum(_deviation_agrees(take.audio, take.sr, p, rng) for take, p in _simulated_takes(2, 300))
    assert compared > 4000
    onset_scenes = pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    for cond in onset_scenes.CONDITIONS:
        sc = onset_scenes.make_scene(7400, cond, duration=1.5)
        compared += _deviation_agrees(sc.audio, sc.sr, OnsetConfig(), rng)
    for sr in (44100, 22050, 48000):
        compared += _deviation_agrees(_hits_in_a_row(onset_scenes, sr), sr, OnsetConfig(), rng)


def _features_agree(y: np.ndarray, sr: int, p: OnsetConfig, rng: np.random.Generator) -> int:
    """Asserts ``onset_model.features`` compiled equals its numpy form, bit for bit, both
    feature versions, on a take's real candidates: all, one, a shuffled half, none;
    the number of candidates compared."""
    from zrob_imrl.audio import onset_model as M
    from zrob_imrl.audio import onsets as O

    e = O.onset_envelope(y, sr, p)
    idx, strengths, snr, _ = O.candidates(len(y), e.env, e.power, e.background, e.n_fft, e.hop, p)
    assert len(idx) > 1
    half = rng.permutation(len(idx))[:len(idx) // 2]
    deviation = O.phase_deviation(y, sr, p)  # what version 4 reads besides
    compared = 0
    for sel in (slice(None), slice(0, 1), half, slice(0, 0)):
        for version in sorted(M.LAYOUTS):
            args = (e.env, e.power, e.background, e.n_fft, idx[sel], strengths[sel], snr[sel], p.lag, version)
            fast = M.features(*args, deviation=deviation)
            plain = M.features(*args, plain=True, deviation=deviation)
            channels, scalars = M.LAYOUTS[version]
            assert fast.patch.shape == (len(idx[sel]), channels, M.BEFORE + M.AFTER + 1)
            assert fast.scalars.shape == (len(idx[sel]), scalars)
            for a, b in zip(fast, plain):
                assert a.dtype == b.dtype == np.float32 and np.array_equal(a, b), (version, len(idx[sel]))
            compared += len(idx[sel])
    return compared


def test_compiled_features_equal_the_plain_features_on_simulated_takes():
    """Also the band groups' sums against ``np.add.reduceat`` at group sizes from 1 row to
    more than numpy's pairwise block (128 terms), and on a broadcast background."""
    from zrob_imrl.audio import kernels as K
    from zrob_imrl.audio import onset_model as M

    rng = np.random.default_rng(3)
    for rows in (16, 17, 64, 100, 16 * 9, 16 * 140, 2300):
        x = (rng.gamma(0.5, 1.0, (rows, 29)) * 1e3).astype(np.float32)
        edges = np.linspace(0, rows, M.BANDS + 1).astype(np.int64)[:-1]
        for a in (x, np.broadcast_to(x[:, :1], x.shape)):
            assert np.array_equal(K.group_sums(a, edges), np.add.reduceat(a, edges, axis=0)), rows
    compared = sum(_features_agree(take.audio, take.sr, p, rng) for take, p in _simulated_takes(3, 200))
    assert compared > 300


def test_compiled_features_equal_the_plain_features_on_recorded_snares():
    """Debian's hydrogen-drumkits snares: the benchmark's scenes, and every hit alone at two rates."""
    onset_scenes = pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    rng = np.random.default_rng(4)
    compared = 0
    for cond in onset_scenes.CONDITIONS:
        sc = onset_scenes.make_scene(7300, cond, duration=1.5)
        compared += _features_agree(sc.audio, sc.sr, OnsetConfig(), rng)
    for sr in (44100, 22050):
        compared += _features_agree(_hits_in_a_row(onset_scenes, sr), sr, OnsetConfig(), rng)
    assert compared > 300


def _screen_agrees(y: np.ndarray, sr: int, p: OnsetConfig) -> int:
    """Asserts the screened detector (the network judges only the candidates that pass
    ``min_snr``) finds the onsets that judging every candidate finds, bit for bit, and
    that the screened candidates' features are the unscreened ones' rows; their number."""
    from zrob_imrl.audio import onsets as O
    from zrob_imrl.audio.onset_model import default_model

    every = dataclasses.replace(p, screen=False)
    screened = detect_onsets(y, sr, dataclasses.replace(p, screen=True))
    assert _bits(screened) == _bits(detect_onsets(y, sr, every))
    e = O.onset_envelope(y, sr, p)
    version = default_model().version
    idx, strengths, snr, f = O.candidates(len(y), e.env, e.power, e.background, e.n_fft, e.hop, p, version,
                                          y=y, sr=sr)
    s_idx, _, _, s_f = O.candidates(len(y), e.env, e.power, e.background, e.n_fft, e.hop, p, version,
                                    screen=True, y=y, sr=sr)
    keep = snr >= p.min_snr
    assert np.array_equal(s_idx, idx[keep])
    if keep.any():
        assert np.array_equal(s_f.patch, f.patch[keep]) and np.array_equal(s_f.scalars, f.scalars[keep])
    if len(idx) > 1:  # a screen that drops the strongest candidate: strengths stay relative to it
        strongest = int(np.argmax(strengths))
        q = dataclasses.replace(p, min_snr=float(np.nextafter(snr[strongest], np.inf)))
        keep = snr >= q.min_snr
        s_f = O.candidates(len(y), e.env, e.power, e.background, e.n_fft, e.hop, q, version, screen=True,
                           y=y, sr=sr)[3]
        if keep.any():
            assert np.array_equal(s_f.scalars, f.scalars[keep])
    return len(screened)


def test_the_screen_finds_the_onsets_of_judging_every_candidate_on_simulated_takes():
    """docs/performance.md, "The screen": a quarter of the candidates through the network."""
    rng = np.random.default_rng(8)
    found = 0
    for midi, overrides, seed in CASES:
        cfg = load_config(overrides=[*overrides, f"seed={seed + 300}"])
        env = DrumEnv(cfg, midi=ROOT / "midi" / midi)
        env.reset()
        for _ in range(6):
            take = env.step(rng.uniform(-1, 1, 4).astype(np.float32))[4]["take"]
            found += _screen_agrees(take.audio, take.sr, cfg.onsets)
        env.close()
    assert found > 100


def test_the_screen_finds_the_onsets_of_judging_every_candidate_on_recorded_snares():
    """The benchmark's scenes of Debian's hydrogen-drumkits snares, every condition."""
    onset_scenes = pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    found = 0
    for k, cond in enumerate(onset_scenes.CONDITIONS):
        for seed in (7400, 7401):
            sc = onset_scenes.make_scene(seed + 10 * k, cond, duration=2.0)
            found += _screen_agrees(sc.audio, sc.sr, OnsetConfig())
    assert found > 60
