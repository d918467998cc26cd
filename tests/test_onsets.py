"""Onset detection: resolution, timing, strength, robustness, rates and channel layouts."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import require_system

from zrob_imrl import detect_onsets
from zrob_imrl.config import OnsetConfig, load_config
from zrob_imrl.errors import AudioError
from zrob_imrl.reward import match_times
from zrob_imrl.sim.acoustics import render

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
QUIET = load_config().acoustics
LAT = QUIET.latency
# the default hand-set peak picking and the onset model (docs/onsets.md, step 4)
RULES, LEARNED = OnsetConfig(method="rules"), OnsetConfig(method="learned")
METHODS = pytest.mark.parametrize("p", [RULES, LEARNED], ids=["rules", "learned"])


def hits_audio(hits, sr=44100, duration=1.0, seed=0, **kw):
    params = QUIET.__class__(**{**QUIET.__dict__, **kw})
    return render(hits, duration, sr=sr, params=params, seed=seed)


@METHODS
@pytest.mark.parametrize("gap", [0.035, 0.05, 0.08])
def test_resolves_rebounds_35_ms_and_more_apart(gap, p):
    # a primary and a rebound at 35 % of its speed, as the soft arm plays them
    y = hits_audio([(0.3, 10.0), (0.3 + gap, 3.5), (0.7, 8.0)])
    o = detect_onsets(y, 44100, p)
    expected = np.array([0.3, 0.3 + gap, 0.7]) + LAT
    assert len(o) == 3
    assert np.max(np.abs(o.times - expected)) < 0.0015


@METHODS
def test_times_onsets_to_a_millisecond(p):
    rng = np.random.default_rng(1)
    times = np.sort(rng.uniform(0.1, 2.8, 12))
    times = times[np.concatenate([[True], np.diff(times) > 0.06])]
    y = hits_audio([(t, rng.uniform(3, 15)) for t in times], duration=3.0)
    o = detect_onsets(y, 44100, p)
    assert len(o) == len(times)
    assert np.median(np.abs(o.times - (times + LAT))) < 0.001


@METHODS
def test_strength_grows_with_loudness(p):
    y = hits_audio([(0.2, 2.0), (0.5, 5.0), (0.8, 12.0)])
    o = detect_onsets(y, 44100, p)
    assert len(o) == 3 and np.all(np.diff(o.strengths) > 0)


@pytest.mark.parametrize("make", [
    lambda rng: np.zeros(44100, np.float32),
    lambda rng: (0.05 * rng.standard_normal(44100)).astype(np.float32),
    lambda rng: (0.2 * sum(np.sin(2 * np.pi * 310 * k * np.arange(44100) / 44100) / k for k in range(1, 8))).astype(np.float32),
])
@METHODS
def test_silence_noise_and_steady_whine_give_no_onsets(make, p):
    assert len(detect_onsets(make(np.random.default_rng(0)), 44100, p)) == 0


@METHODS
def test_hits_under_a_loud_motor_whine(p):
    t = np.arange(44100) / 44100
    whine = 0.1 * sum(np.sin(2 * np.pi * 280 * k * t) / k for k in range(1, 8))
    y = hits_audio([(0.25, 6.0), (0.6, 6.0)]) + whine.astype(np.float32)
    o = detect_onsets(y, 44100, p)
    np.testing.assert_allclose(o.times, np.array([0.25, 0.6]) + LAT, atol=0.0015)


@METHODS
@pytest.mark.parametrize("sr", [22050, 44100, 48000])
def test_sample_rates(sr, p):
    y = hits_audio([(0.2, 8.0), (0.5, 8.0), (0.535, 3.0)], sr=sr)
    o = detect_onsets(y, sr, p)
    np.testing.assert_allclose(o.times, np.array([0.2, 0.5, 0.535]) + LAT, atol=0.002)


@METHODS
def test_multichannel_layouts_agree(p):
    y = hits_audio([(0.2, 8.0), (0.6, 4.0)])
    mono = detect_onsets(y, 44100, p).times
    assert len(mono) == 2
    stereo_cn = np.stack([y, 0.8 * y])   # librosa's (channels, n)
    stereo_nc = stereo_cn.T.copy()       # sounddevice's (n, channels)
    np.testing.assert_allclose(detect_onsets(stereo_cn, 44100, p).times, mono, atol=1e-4)
    np.testing.assert_allclose(detect_onsets(stereo_nc, 44100, p).times, mono, atol=1e-4)


def test_bad_input():
    with pytest.raises(AudioError, match="NaN"):
        detect_onsets(np.array([0.0, np.nan] * 1000), 44100)
    with pytest.raises(AudioError, match="sample rate"):
        detect_onsets(np.zeros(1000), 1000)
    with pytest.raises(AudioError, match="1-D or 2-D"):
        detect_onsets(np.zeros((2, 2, 100)), 44100)
    assert len(detect_onsets(np.zeros(0), 44100)) == 0


def isolated_strokes(p: OnsetConfig, sr: int = 44100):
    """Every benchmark snare hit once, 0.7 s apart, at 0.6 of full scale, detected with ``p``:
    (onsets, true onset times, each true onset's distance to the nearest detected one)."""
    onset_scenes = pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    samples = onset_scenes.load_samples(sr)
    y = np.zeros(int(sr * (0.7 * len(samples) + 1)), np.float32)
    truth = []
    for i, s in enumerate(samples):
        start = int((0.2 + 0.7 * i) * sr)
        y[start:start + len(s.audio)] += 0.6 * s.audio
        truth.append((start + s.pre) / sr)
    truth = np.array(truth)
    o = detect_onsets(y, sr, p)
    return o, truth, np.array([np.min(np.abs(o.times - t)) for t in truth])


def test_real_snare_recordings_single_strokes():
    """Recorded snares (Debian's hydrogen-drumkits), one stroke at a time, 0.7 s apart, by
    the rules (the default's own case is ``test_onset_model_on_isolated_real_snare_strokes``)."""
    o, truth, err = isolated_strokes(RULES)
    assert np.all(err < 0.006) and np.median(err) < 0.001 and np.mean(err < 0.003) >= 0.9
    # a few recordings hold a second burst of their own (snare wires) 20-70 ms later
    assert len(truth) <= len(o) <= len(truth) + 3


def test_real_snare_rebounds_on_held_out_scenes():
    """Recorded snares as single, double and triple strokes (35-80 ms apart, rebounds at
    35-65 %), on scenes the detector was not tuned on (the benchmark uses seeds 1000+,
    tuning used 5000+), by the rules.  Pins the rebound timing of docs/onsets.md, step 5:
    the earlier pipeline (12 ms frames, one-step refine) scored 0.88 here, this one 0.92."""
    onset_scenes = pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    scores, errs = [], []
    for seed in range(7000, 7008):
        sc = onset_scenes.make_scene(seed, "clean", duration=3.0)
        est = detect_onsets(sc.audio, sc.sr, RULES).times
        m = match_times(sc.onsets, est, 0.02)
        scores.append(2 * len(m.pairs) / (len(sc.onsets) + len(est)))
        errs += list(np.abs(m.errors[np.isfinite(m.errors)]))
    assert np.mean(scores) >= 0.9, np.round(scores, 3)
    assert np.median(errs) <= 0.003


def test_votes_merge_one_stroke_and_keep_a_rebound():
    from zrob_imrl.audio.onset_model import vote

    # three candidates of one slowly building hit vote within 5 ms; a rebound 35 ms later
    times = np.array([0.100, 0.103, 0.1045, 0.139])
    prob = np.array([0.6, 0.9, 0.7, 0.8])
    strength = np.array([0.2, 0.5, 0.4, 0.3])
    t, votes, s = vote(times, prob, strength)
    np.testing.assert_allclose(t, [0.103, 0.139])
    np.testing.assert_allclose(votes, [2.2, 0.8])
    np.testing.assert_allclose(s, [0.5, 0.3])
    assert len(vote(np.zeros(0), np.zeros(0), np.zeros(0))[0]) == 0


def test_rules_method_still_detects():
    from zrob_imrl.config import OnsetConfig

    y = hits_audio([(0.3, 10.0), (0.335, 3.5), (0.7, 8.0)])
    o = detect_onsets(y, 44100, OnsetConfig(method="rules"))
    np.testing.assert_allclose(o.times, np.array([0.3, 0.335, 0.7]) + LAT, atol=0.0015)


def test_onset_model_never_heard_the_benchmark_drums():
    """The shipped weights record the hits they were trained on; none is a benchmark hit."""
    from zrob_imrl.audio.onset_model import OnsetModel, default_model

    onset_scenes = pytest.importorskip("onset_scenes")
    from importlib import resources

    with resources.files("zrob_imrl.audio").joinpath("onset_model.npz").open("rb") as f:
        trained_on = set(np.load(f)["training_hits"].tolist())
    rendered = {h for h in trained_on if h.startswith("sf:")}
    assert len(trained_on - rendered) >= 40 and len(rendered) >= 40
    # every rendered hit is one the spec names: sf:<font>:<program>:<note>:v<velocity>
    spec = {(font.split(".")[0], str(prog), str(note)) for font, _, progs, notes in onset_scenes.SOUNDFONT_HITS
            for prog in progs for note in notes}
    for h in rendered:
        _, font, prog, note, v = h.split(":")
        assert (font, prog, note) in spec and int(v[1:]) in onset_scenes.SOUNDFONT_VELOCITIES, h
        assert "Black_Pearl" not in font  # the benchmark's Black Pearl kit
    if onset_scenes.available():
        assert not trained_on & {p.name for p in onset_scenes.sample_paths()}
        hits = {p.name for p in onset_scenes.sample_paths(tuple(onset_scenes.TRAIN_GLOBS))}
        # the shipped model was trained before BJA Pacific's four "Snare Roll" files were
        # found to be rolls and left out of TRAIN_GLOBS (docs/onsets.md, "Rolls among the hits")
        rolls = {p.name for p in onset_scenes.sample_paths(onset_scenes.ROLL_GLOBS)}
        assert trained_on - rendered in (hits, hits | rolls)
    if onset_scenes.soundfonts_available():
        # and before the renders that strike again were left out (onset_scenes.font_samples)
        assert rendered in ({s.name for s in onset_scenes.soundfont_samples()},
                            {s.name for s in onset_scenes.soundfont_samples(restriking=True)})
    assert isinstance(default_model(), OnsetModel)


def test_every_shipped_model_is_named_and_an_unknown_name_is_refused(tmp_path, capsys):
    """``onsets.model`` names the package's models (``SHIPPED``; "" the newest): each loads by
    its name and its digest is its file's, a config file's name is not read as a path beside
    the file, and a name that is none of them is one line and exit 2 before any run is made."""
    import hashlib
    from importlib import resources

    from zrob_imrl.audio.onset_model import (MODEL_FILE, SHIPPED, default_model, model_digest, model_for,
                                             shipped_name)
    from zrob_imrl.cli import main

    assert SHIPPED["shipped:3"] == MODEL_FILE and model_for("shipped:3") is default_model() is model_for("")
    newest = default_model()
    assert (int(newest.weights["recipe"]), newest.version, newest.min_prob) == (10, 4, 0.3)
    assert int(model_for("shipped:2").weights["recipe"]) == 7 and model_for("shipped:2").min_prob == 0.5
    assert "recipe" not in model_for("shipped:1").weights
    for name, file in SHIPPED.items():
        digest = hashlib.sha256(resources.files("zrob_imrl.audio").joinpath(file).read_bytes()).hexdigest()
        assert model_digest(name) == digest and shipped_name(digest) == name
    assert shipped_name("0" * 64) is None
    with pytest.raises(AudioError, match="'shipped:9' is not a shipped onset model"):
        model_for("shipped:9")
    rig = tmp_path / "rig.yaml"
    rig.write_text("onsets:\n  model: shipped:1\n")
    assert load_config(rig).onsets.model == "shipped:1"
    code = main(["train", "--midi", str(Path(__file__).resolve().parents[1] / "midi" / "straight_eighths.mid"), "--episodes", "1", "--steps", "2",
                 "--quiet", "--set", "onsets.model=shipped:9", "--set", f"train.runs_dir={tmp_path / 'runs'}"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "shipped:1, shipped:2, shipped:3" in err
    assert not any((tmp_path / "runs").glob("*/*"))                 # no run was made


def test_digital_silence_is_heard_over_a_noise_floor():
    """A take holding 10 ms or more at or under one 24-bit step is heard by the learned detector
    over a fixed white floor 50 dB under its peak sample (docs/onsets.md, "Digital silence");
    9 ms, or a floor of its own, leaves the take as it is, the very array; so does silence alone."""
    from zrob_imrl.audio.onsets import NOISE_FLOOR_DB, has_digital_silence, with_noise_floor

    sr = 44100
    rng = np.random.default_rng(5)
    y = np.zeros(sr, np.float32)
    y[1000:2000] = 0.4 * rng.standard_normal(1000)
    assert has_digital_silence(y, sr)
    floored = with_noise_floor(y, sr)
    added = floored - y
    assert np.isclose(20 * np.log10(np.std(added) / np.abs(y).max()), -NOISE_FLOOR_DB, atol=0.2)
    assert np.array_equal(floored, with_noise_floor(y.copy(), sr))           # the same take, the same floor
    gapped = 1e-3 * rng.standard_normal(sr).astype(np.float32)
    gapped[5000:5000 + int(0.009 * sr)] = 0.0                               # 9 ms of zeros: not yet
    assert not has_digital_silence(gapped, sr) and with_noise_floor(gapped, sr) is gapped
    gapped[5000:5000 + int(0.010 * sr)] = 2.0 ** -24                         # 10 ms under one step
    assert has_digital_silence(gapped, sr)
    silence = np.zeros(sr, np.float32)
    assert with_noise_floor(silence, sr) is silence and len(detect_onsets(silence, sr)) == 0


def test_the_simulated_rig_never_gives_digital_silence():
    """Its takes carry room noise, so the floor never applies: rewards are what they were."""
    from zrob_imrl.audio.onsets import has_digital_silence
    from zrob_imrl.latent import plan_from_action
    from zrob_imrl.rig import SimRig
    from zrob_imrl.score import load_midi

    cfg = load_config()
    rng = np.random.default_rng(0)
    for midi in sorted((Path(__file__).resolve().parents[1] / "midi").glob("*.mid")):
        rig = SimRig(cfg)
        for _ in range(3):
            take = rig.perform(plan_from_action(load_midi(midi, cfg), rng.uniform(-1, 1, 4), cfg))
            assert not has_digital_silence(take.audio, take.sr)


def test_same_recording_tells_a_copy_from_another_hit():
    """The training script's guard against benchmark hits coming back through a soundfont."""
    onset_scenes = pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    a, b = onset_scenes.load_samples()[:2]
    copy = np.concatenate([np.zeros(37, np.float32), 0.3 * a.audio])  # quieter, 0.8 ms later
    assert onset_scenes._same_recording(copy, a.audio)
    assert not onset_scenes._same_recording(b.audio, a.audio)


def test_onset_model_refuses_another_feature_layout(tmp_path):
    from zrob_imrl.audio.onset_model import OnsetModel

    path = tmp_path / "m.npz"
    np.savez(path, feature_version=1, bands=8, before=24, after=12, n_scalars=22, offset_scale=0.01)
    with pytest.raises(AudioError, match="feature layout"):
        OnsetModel.load(path)
    with pytest.raises(AudioError, match="cannot read"):
        OnsetModel.load(tmp_path / "missing.npz")


def test_a_model_carries_its_own_threshold_and_the_config_overrides_it(tmp_path):
    """``onsets.min_prob`` empty (the default) keeps a candidate at the model file's own
    ``min_prob`` (0.5 for a file that records none); a value in the config overrides it; a
    calibration's fine-tune keeps its base's; a threshold outside (0, 1) is refused."""
    import dataclasses

    from zrob_imrl.audio import onset_tuning
    from zrob_imrl.audio import onsets as O
    from zrob_imrl.audio.onset_model import DEFAULT_MIN_PROB, OnsetModel, model_for

    base = model_for("shipped:2")  # recipe 7, which records no threshold
    assert "min_prob" not in base.weights and base.min_prob == DEFAULT_MIN_PROB == 0.5
    # two strokes with rebounds and a single one over noise: recipe 7 gives the 40 ms rebound
    # 0.995, the strokes 0.999-1.0 (and the tails' peaks under 0.12)
    y = hits_audio([(0.2, 10.0), (0.24, 2.0), (0.5, 8.0), (0.53, 1.0), (0.8, 6.0)], seed=3)
    y = y + np.random.default_rng(0).normal(0, 0.004, len(y)).astype(np.float32)

    def with_threshold(q):
        path = tmp_path / f"m{q}.npz"
        OnsetModel(dict(base.weights, min_prob=np.float64(q))).save(path)
        return str(path)

    def times(model, min_prob=None):
        return detect_onsets(y, 44100, dataclasses.replace(LEARNED, model=model, min_prob=min_prob)).times

    strict, lax = with_threshold(0.997), with_threshold(0.05)
    assert OnsetModel.load(strict).min_prob == 0.997  # as given (float64), not rounded to float32
    np.testing.assert_array_equal(times(strict), times(strict, 0.997))
    np.testing.assert_array_equal(times(strict, 0.5), times("shipped:2"))  # the config's value wins
    np.testing.assert_array_equal(times("shipped:2"), times("shipped:2", 0.5))  # none recorded: 0.5
    np.testing.assert_array_equal(times(lax), times("shipped:2", 0.05))
    assert len(times(strict)) < len(times("shipped:2"))  # the rebound at 0.24 s is dropped
    # a calibration's fine-tune (zrob calibrate --onsets) keeps the threshold of its base
    env, P, bg, n_fft, hop = O.onset_envelope(y, 44100, LEARNED)
    _, _, _, f = O.candidates(len(y), env, P, bg, n_fft, hop, LEARNED)
    labels = (np.arange(len(f.patch)) % 2).astype(np.float32)
    tuned = onset_tuning.fine_tune(OnsetModel.load(strict), f.patch, f.scalars, labels,
                                   np.zeros(len(labels), np.float32), epochs=1, lr=1e-4)
    assert tuned.min_prob == 0.997
    for bad in (0.0, 1.0, 1.5):
        np.savez(tmp_path / "bad.npz", **dict(base.weights, min_prob=np.float64(bad)))
        with pytest.raises(AudioError, match="min_prob"):
            OnsetModel.load(tmp_path / "bad.npz")


def test_a_model_of_two_members_is_their_mean_and_saves_as_one_file(tmp_path):
    """``OnsetModel.combine``: per candidate the members' mean probability and offset (numpy's
    float32 mean of the two), on the same features; the file holds both networks and reads back
    to the same model; a member is the model it came from; a calibration's fine-tune tunes each
    member and keeps one model of two at the base's threshold; models of other feature versions
    are not combined, and a file that claims members it does not hold is refused."""
    import dataclasses

    from zrob_imrl.audio import onset_tuning
    from zrob_imrl.audio import onsets as O
    from zrob_imrl.audio.onset_model import OnsetModel, model_for

    a = model_for("shipped:3")
    b = OnsetModel(dict(a.weights, f2_bias=a.weights["f2_bias"] + np.float32(0.7),
                        c1_weight=a.weights["c1_weight"] * np.float32(0.9)))
    both = OnsetModel.combine([a, b])
    assert len(both.members) == 2 and both.version == 4 and both.min_prob == a.min_prob == 0.3
    y = hits_audio([(0.2, 10.0), (0.24, 2.0), (0.5, 8.0), (0.8, 6.0)], seed=4)
    y = y + np.random.default_rng(1).normal(0, 0.004, len(y)).astype(np.float32)
    env, P, bg, n_fft, hop = O.onset_envelope(y, 44100, LEARNED)
    _, _, _, f = O.candidates(len(y), env, P, bg, n_fft, hop, LEARNED, 4, y=y, sr=44100)
    (pa, oa), (pb, ob), (p2, o2) = a.predict(f), b.predict(f), both.predict(f)
    assert len(p2) > 3 and not np.array_equal(pa, pb)
    assert np.array_equal(p2, np.mean([pa, pb], axis=0, dtype=np.float32))
    assert np.array_equal(o2, np.mean([oa, ob], axis=0, dtype=np.float32))
    path = both.save(tmp_path / "two.npz")
    again = OnsetModel.load(path)
    assert np.array_equal(again.predict(f)[0], p2) and again.min_prob == 0.3
    assert np.array_equal(again.member(1).predict(f)[0], pb) and np.array_equal(again.member(0).predict(f)[0], pa)
    np.testing.assert_array_equal(detect_onsets(y, 44100, dataclasses.replace(LEARNED, model=str(path))).times,
                                  O.detect_onsets(y, 44100, LEARNED, model=both).times)
    labels = (np.arange(len(f.patch)) % 2).astype(np.float32)
    tuned = onset_tuning.fine_tune(both, f.patch, f.scalars, labels, np.zeros(len(labels), np.float32),
                                   epochs=1, lr=1e-4)
    alone = onset_tuning.fine_tune(b, f.patch, f.scalars, labels, np.zeros(len(labels), np.float32),
                                   epochs=1, lr=1e-4, seed=1)
    assert len(tuned.members) == 2 and tuned.min_prob == 0.3
    assert np.array_equal(tuned.member(1).predict(f)[0], alone.predict(f)[0])
    with pytest.raises(AudioError, match="feature versions"):
        OnsetModel.combine([a, model_for("shipped:2")])
    for count in (0, 1, 2):
        np.savez(tmp_path / "bad.npz", **dict(a.weights, members=np.int64(count)))
        with pytest.raises(AudioError, match="members"):
            OnsetModel.load(tmp_path / "bad.npz")


def test_a_member_that_looks_back_less_reads_the_last_frames_of_a_longer_patch(tmp_path):
    """A model may look further back than ``BEFORE`` (its file's ``before``; 48 frames is rules
    19-22's patch, docs/onsets.md): the 24-frame patch is the last frames of the 48-frame one for
    feature versions 1, 3 and 4, plain and compiled, with the same scalars; a 24-frame and a 48-frame
    network as one model (``combine``) give the float32 mean of each on its own patch; detection
    makes the combined model's patch; the file, a member and a calibration's fine-tune keep each
    member's look-back; a look-back out of range, a member that looks further back than the
    features, version 2 (whose tail fit reads the whole patch) mixed, and features of another
    length are refused."""
    import dataclasses

    from zrob_imrl.audio import onset_tuning
    from zrob_imrl.audio import onsets as O
    from zrob_imrl.audio.onset_model import OnsetModel, model_for

    y = hits_audio([(0.2, 10.0), (0.24, 2.0), (0.5, 8.0), (0.53, 1.5), (0.8, 6.0)], seed=5)
    y = y + np.random.default_rng(2).normal(0, 0.004, len(y)).astype(np.float32)
    env, P, bg, n_fft, hop = O.onset_envelope(y, 44100, LEARNED)

    def feats(version, before=None, plain=False):
        return O.candidates(len(y), env, P, bg, n_fft, hop, LEARNED, version, plain, y=y, sr=44100, before=before)[3]

    for version in (1, 3, 4):
        for plain in (False, True):
            short, long = feats(version, plain=plain), feats(version, 48, plain)
            assert long.patch.shape[2] == 61 and short.patch.shape[2] == 37
            assert np.array_equal(long.patch[:, :, 24:], short.patch) and np.array_equal(long.scalars, short.scalars)
            assert not np.array_equal(long.patch[:, :, :24], short.patch[:, :, :24])  # it does see further back
    f24, f48 = feats(4), feats(4, 48)
    a = model_for("shipped:3")
    import torch

    torch.manual_seed(0)  # a network of the 48-frame layout (untrained: the slicing is what is tested)
    net = onset_tuning.make_net(a.channels, 61, a.n_scalars)
    b = OnsetModel(onset_tuning.model_weights(onset_tuning.net_weights(net), float(a.w["patch_scale"]),
                                              a.w["scalar_mean"], a.w["scalar_std"], 4, before=48,
                                              min_prob=np.float64(0.3)))
    assert b.before == 48 and b.look_backs == [48]
    both = OnsetModel.combine([a, b])
    assert both.before == 48 and both.look_backs == [24, 48] and both.min_prob == 0.3
    (pa, oa), (pb, ob), (p2, o2) = a.predict(f24), b.predict(f48), both.predict(f48)
    assert len(p2) > 3 and not np.array_equal(pa, pb)
    assert np.array_equal(p2, np.mean([pa, pb], axis=0, dtype=np.float32))
    assert np.array_equal(o2, np.mean([oa, ob], axis=0, dtype=np.float32))
    assert np.array_equal(both.predict(f48, plain=True)[0], p2)
    again = OnsetModel.load(both.save(tmp_path / "mixed.npz"))
    assert again.before == 48 and again.look_backs == [24, 48] and np.array_equal(again.predict(f48)[0], p2)
    assert again.member(0).before == 24 and np.array_equal(again.member(0).predict(f24)[0], pa)
    assert again.member(1).before == 48 and np.array_equal(again.member(1).predict(f48)[0], pb)
    assert OnsetModel.combine([a, a]).before == 24 and "m0.look_back" not in OnsetModel.combine([a, a]).weights
    np.testing.assert_array_equal(detect_onsets(y, 44100, dataclasses.replace(LEARNED, model=str(tmp_path / "mixed.npz"))).times,
                                  O.detect_onsets(y, 44100, LEARNED, model=both).times)
    labels = (np.arange(len(f48.patch)) % 2).astype(np.float32)
    zeros = np.zeros(len(labels), np.float32)
    tuned = onset_tuning.fine_tune(both, f48.patch, f48.scalars, labels, zeros, epochs=1, lr=1e-4)
    alone = onset_tuning.fine_tune(a, f24.patch, f24.scalars, labels, zeros, epochs=1, lr=1e-4)
    assert tuned.look_backs == [24, 48] and np.array_equal(tuned.member(0).predict(f24)[0], alone.predict(f24)[0])
    with pytest.raises(AudioError, match="patches of 61 frames"):
        both.predict(f24)
    with pytest.raises(AudioError, match="patches of 61 frames"):
        onset_tuning.fine_tune(b, f24.patch, f24.scalars, labels[:len(f24.patch)], zeros[:len(f24.patch)], epochs=1, lr=1e-4)
    for bad in (0, 97):
        with pytest.raises(AudioError, match="feature layout"):
            OnsetModel(dict(a.weights, before=np.int64(bad)))
    with pytest.raises(AudioError, match="look back"):
        OnsetModel(dict(again.weights, **{"m0.look_back": np.int64(60)}))
    v2 = dict(a.weights, feature_version=2, n_scalars=np.int64(38))
    with pytest.raises(AudioError, match="version 2"):
        OnsetModel(dict(v2, members=np.int64(2), **{f"m0.{k}": v for k, v in a.w.items()},
                        **{f"m1.{k}": v for k, v in a.w.items()}, **{"m0.look_back": np.int64(12)}))


def test_training_script_makes_a_model_that_loads(tmp_path):
    """scripts/train_onset_model.py end to end on a few scenes (the shipped model used 3200)."""
    pytest.importorskip("onset_scenes")  # benchmarks/ on the path
    require_system("hydrogen")
    import runpy

    from zrob_imrl.audio.onset_model import OnsetModel

    script = Path(__file__).resolve().parent.parent / "scripts" / "train_onset_model.py"
    main = runpy.run_path(str(script))["main"]
    out = tmp_path / "m.npz"
    assert main(["--scenes", "6", "--epochs", "1", "--workers", "1", "--members", "1", "--out", str(out)]) == 0
    model = OnsetModel.load(out)
    from zrob_imrl.audio import onsets as O

    y = hits_audio([(0.3, 10.0), (0.7, 8.0)])
    env, P, bg, n_fft, hop = O.onset_envelope(y, 44100, LEARNED)
    idx, _, _, f = O.candidates(len(y), env, P, bg, n_fft, hop, LEARNED, model.version, y=y, sr=44100)
    assert model.version == 4 and model.min_prob == 0.3  # the script's defaults: the shipped model's
    prob, offset = model.predict(f)
    assert len(idx) >= 2 and prob.shape == offset.shape == (len(idx),) and np.all((prob >= 0) & (prob <= 1))
    # --members 2: seeds 0 and 1 on the same candidates, one file; its first member is seed 0's model
    two = tmp_path / "two.npz"
    assert main(["--scenes", "6", "--epochs", "1", "--workers", "1", "--members", "2", "--out", str(two)]) == 0
    pair = OnsetModel.load(two)
    assert len(pair.members) == 2 and list(pair.weights["member_seeds"]) == [0, 1]
    assert [int(pair.member(i).weights["seed"]) for i in (0, 1)] == [0, 1]
    assert np.array_equal(pair.member(0).predict(f)[0], prob)
    one = tmp_path / "one.npz"  # and its second is seed 1's alone
    assert main(["--scenes", "6", "--epochs", "1", "--workers", "1", "--members", "1", "--seed", "1", "--out", str(one)]) == 0
    assert np.array_equal(pair.member(1).predict(f)[0], OnsetModel.load(one).predict(f)[0])
    assert not np.array_equal(pair.member(1).predict(f)[0], prob)
    assert main(["--members", "0", "--out", str(tmp_path / "none.npz")]) == 2
    # --before 48: a patch reaching 140 ms back; as one model with the 24-frame one, on its features
    far = tmp_path / "far.npz"
    assert main(["--scenes", "6", "--epochs", "1", "--workers", "1", "--before", "48", "--out", str(far)]) == 0
    both = OnsetModel.combine([model, OnsetModel.load(far)])
    assert both.look_backs == [24, 48]
    f48 = O.candidates(len(y), env, P, bg, n_fft, hop, LEARNED, 4, y=y, sr=44100, before=48)[3]
    assert np.array_equal(both.member(0).predict(f48._replace(patch=f48.patch[:, :, 24:]))[0], prob)
    assert not np.array_equal(both.predict(f48)[0], prob)
    assert main(["--before", "0", "--out", str(tmp_path / "none.npz")]) == 2


def test_onset_model_on_held_out_scenes_beats_the_rules():
    """Seeds 7000+ were used for neither the rules' tuning (5000+) nor the benchmark (1000+);
    the model has heard none of these drums.  Measured: learned 0.971 / 0.982 / 0.931 /
    0.910 (clean, noise, whine, reverb; mean 0.949), rules 0.920 / 0.922 / 0.854 / 0.868
    (0.891)."""
    onset_scenes = pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    f1 = {"rules": [], "learned": []}
    for cond in onset_scenes.CONDITIONS:
        for seed in range(7000, 7008):
            sc = onset_scenes.make_scene(seed, cond, duration=3.0)
            for name, p in (("rules", RULES), ("learned", LEARNED)):
                est = detect_onsets(sc.audio, sc.sr, p).times
                m = match_times(sc.onsets, est, 0.02)
                f1[name].append(2 * len(m.pairs) / (len(sc.onsets) + len(est)))
    assert np.mean(f1["learned"]) >= 0.935
    assert np.mean(f1["learned"]) >= np.mean(f1["rules"]) + 0.03


def test_onset_model_on_isolated_real_snare_strokes():
    """The model's known weakness (docs/onsets.md): on some long-sustain snares it hears a
    rebound 25-45 ms after a single stroke (7 of 23 here; 8 with the model shipped before).
    Every hit is still found and timed; each extra onset lies at least ``min_gap`` (25 ms)
    after the hit's detected onset and is quieter than the hit."""
    o, truth, err = isolated_strokes(LEARNED)
    assert np.all(err < 0.006) and np.median(err) < 0.001
    extra = [(t, s) for t, s in zip(o.times, o.strengths) if np.min(np.abs(truth - t)) > 0.006]
    assert len(extra) <= 10
    for t, s in extra:
        k = int(np.argmin(np.abs(o.times - truth[truth < t].max())))
        assert t - o.times[k] >= LEARNED.min_gap and s < o.strengths[k]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_band_medians_are_numpys_median_bit_for_bit(dtype):
    """The detector's band medians (one np.partition) against np.median: odd and even row
    lengths, ties, signed zeros, the spectrogram's 621 frames."""
    from zrob_imrl.audio.onsets import _band_medians

    rng = np.random.default_rng(0)
    for n in [*range(1, 24), 620, 621, 622]:
        x = rng.standard_normal((5, n)).astype(dtype)
        for case in (x, np.round(2 * x), np.abs(x) ** 3, -np.zeros_like(x)):
            want = np.median(case, axis=1, keepdims=True)
            got = _band_medians(case)
            assert got.dtype == want.dtype and got.shape == want.shape
            assert got.tobytes() == want.tobytes(), (n, case[:, :4])


def test_the_mel_bank_is_librosas_bit_for_bit():
    """``melbank.mel_filters`` (the detector's, without importing librosa) against
    ``librosa.filters.mel(norm=None)``: every float32 bit, over sample rates, FFT sizes, band
    counts and edges on both sides of the Slaney scale's 1 kHz knee (a band edge exactly there
    included); and on the detector's own setting."""
    import itertools
    import warnings

    import librosa

    from zrob_imrl.audio.melbank import mel_filters

    cases = 0
    for sr, n_fft, n_mels, fmin, fmax in itertools.product(
            (16000, 22050, 44100, 48000, 96000), (64, 1024, 4096), (8, 64, 256), (0.0, 40.0, 1000.0, 1500.0),
            (1000.0, 16000.0)):
        fmax = min(fmax, sr / 2.0)
        if fmax <= fmin:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # librosa's warning on empty bands
            want = librosa.filters.mel(sr=sr, n_fft=n_fft, n_mels=n_mels, fmin=fmin, fmax=fmax, norm=None)
        got = mel_filters(sr, n_fft, n_mels, fmin, fmax)
        assert got.dtype == want.dtype == np.float32 and got.shape == want.shape
        assert np.array_equal(got.view(np.uint32), want.view(np.uint32)), (sr, n_fft, n_mels, fmin, fmax)
        cases += 1
    assert cases == 270
    cfg = OnsetConfig()
    want = librosa.filters.mel(sr=44100, n_fft=1024, n_mels=cfg.n_mels, fmin=cfg.fmin, fmax=cfg.fmax, norm=None)
    assert np.array_equal(mel_filters(44100, 1024, cfg.n_mels, cfg.fmin, cfg.fmax).view(np.uint32), want.view(np.uint32))


def test_onset_detection_does_not_import_librosa():
    """Both detection methods run without loading librosa's modules (about 1.1 s of CPU a
    process, half of a ``zrob onsets FILE``): a fresh interpreter, after detecting, holds none."""
    import subprocess

    code = ("import sys, numpy as np\n"
            "from zrob_imrl import detect_onsets\n"
            "from zrob_imrl.config import OnsetConfig\n"
            "from zrob_imrl.sim.acoustics import render\n"
            "y = render([(0.1, 1.0), (0.5, 1.5)], 1.0, 44100, seed=1)\n"
            "n = [len(detect_onsets(y, 44100, OnsetConfig(method=m))) for m in ('learned', 'rules')]\n"
            "print(n, sorted(k for k in sys.modules if k.split('.')[0] == 'librosa'))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[2, 2] []"


def _take_of_strokes(peaks, bands: int = 16, frames: int = 420, extra=()):
    """Band levels (dB) of strokes that all ring alike: a peak at 0 dB, then a tail that decays
    and swings by +-3 dB (a head's beats); ``extra``: (frame, dB) rebounds, each with the same
    tail from its own peak.  Power-summed over a -80 dB floor."""
    d = np.arange(frames, dtype=np.float64)
    power = np.full((bands, frames), 1e-8)
    band = np.arange(bands)[:, None]
    for f0, db in [(p, 0.0) for p in peaks] + list(extra):
        k = d - f0
        tail = np.where(k >= 0, db - (0.4 + 0.02 * band) * k + 3.0 * np.sin(k / 2.5 + band), -200.0)
        power += 10 ** (tail / 10)
    return (10 * np.log10(power)).astype(np.float32)


def test_version_3_reads_a_candidate_against_the_takes_other_strokes_tails():
    """A tail's own swing, which every stroke of the drum has at the same time after its peak,
    leaves no residual; a rebound 8 dB under the primary's peak leaves its energy above the
    tail; the rebound's own primary is left out of the median it is read against."""
    from zrob_imrl.audio import onset_model as M

    peaks = [30, 110, 190, 270, 350]
    level = _take_of_strokes(peaks, extra=[(200, -8.0)])
    swing = 110 + 8                      # a rise of the tail of a stroke without a rebound
    idx = np.array(sorted(peaks + [swing, 200]), dtype=np.int64)
    rel = np.where(np.isin(idx, peaks), 0.0, -12.0)
    R, S = M.template_residual(level, idx, rel)
    assert R.shape == (len(idx), M.BANDS, M.BEFORE + M.AFTER + 1) and S.shape == (len(idx), 3)
    assert list(M.anchors(idx, rel)) == [k for k, i in enumerate(idx) if i in peaks]
    at = M.BEFORE                         # the candidate's own frame in the patch
    s, r = list(idx).index(swing), list(idx).index(200)
    assert np.abs(R[s]).max() < 0.05                       # the same tail as the others': nothing above it
    band = np.arange(M.BANDS)
    tail = -(0.4 + 0.02 * band) * 10 + 3.0 * np.sin(10 / 2.5 + band)       # the primary's tail 10 frames on
    rebound = -8.0 + 3.0 * np.sin(band)                                     # the rebound at its own peak
    above = 10 * np.log10(1 + 10 ** ((rebound - tail) / 10))               # what it adds to the tail
    assert np.allclose(R[r, :, at], above, atol=0.05) and above.mean() > 2.0
    assert S[r, 0] == np.float32(10 / M.TAIL) and S[r, 1] == 4 and S[r, 2] == -12.0
    first = list(idx).index(30)                             # no stroke before: no residual
    assert not R[first].any() and tuple(S[first]) == (1.0, 0.0, 0.0)
    # the primary's own tail (which holds the rebound) is not in the median: with it, the
    # rebound would be read against itself on a take of two strokes
    two = np.array([110, 190, 200], dtype=np.int64)
    R2, S2 = M.template_residual(_take_of_strokes([110, 190], extra=[(200, -8.0)]), two, np.array([0.0, 0.0, -12.0]))
    assert S2[2, 1] == 1 and np.allclose(R2[2, :, at], above, atol=0.05)
    # the candidates in another order: each its same features
    order = np.random.default_rng(1).permutation(len(idx))
    Ro, So = M.template_residual(level, idx[order], rel[order])
    assert np.array_equal(Ro, R[order]) and np.array_equal(So, S[order])
    # one stroke alone gives nothing to read against
    R1, S1 = M.template_residual(level, idx[:1], rel[:1])
    assert not R1.any() and S1[0, 1] == 0


def test_version_4_phase_deviation_predicts_a_ringing_mode_and_sees_it_struck_again():
    """A decaying partial (a drum's mode, its level swelling and ebbing by 3 dB as a tail's
    beats do) is predicted by its phase advance: its deviation stays under -20 dB; white
    noise is predicted far less well (about -7 dB: the frames overlap by seven eighths, else
    it would be +3 dB, twice its power).  The mode struck again 6 dB under its ringing level,
    with another phase, changes the band's level by under 1.5 dB and its deviation by more
    than 5 dB: what version 4 gives the network beside the levels."""
    from zrob_imrl.audio import onset_model as M
    from zrob_imrl.audio import onsets
    from zrob_imrl.audio.onsets import onset_envelope, phase_deviation

    p = OnsetConfig()
    sr, n = 44100, 44100
    t = np.arange(n) / sr
    swell = 10 ** ((3.0 * np.sin(2 * np.pi * 12 * t)) / 20)
    _, hop, fb, _ = onsets._frame_setup(sr, p.frame, p.hop, p.n_mels, p.fmin, p.fmax)
    loud = np.argmax(fb.toarray()[:, int(round(330 / (sr / 1024)))])   # the mel band of a 330 Hz mode
    beating = (0.5 * np.exp(-t / 0.8) * swell * np.sin(2 * np.pi * 330 * t)).astype(np.float32)
    assert np.median(phase_deviation(beating, sr, p)[loud, 10:-10]) < -20
    noise = np.random.default_rng(3).standard_normal(n).astype(np.float32) * 0.01
    assert -12 < np.median(phase_deviation(noise, sr, p)[:, 10:-10]) < -3
    mode = (0.5 * np.exp(-t / 0.8) * np.sin(2 * np.pi * 330 * t)).astype(np.float32)
    start = sr // 2
    k = np.arange(n - start) / sr
    again = 0.5 * np.exp(-0.5 / 0.8) * 10 ** (-6 / 20) * np.exp(-k / 0.3) * np.sin(2 * np.pi * 330 * k + 1.9)
    y = mode.copy()
    y[start:] += again.astype(np.float32)
    d, dy = phase_deviation(mode, sr, p), phase_deviation(y, sr, p)
    assert np.median(d[loud, 10:-10]) < -30          # without the beats, better predicted still
    f0 = start // hop
    assert dy[loud, f0 - 2:f0 + 8].max() - np.median(d[loud, f0 - 20:f0 - 4]) > 5
    level = 10 * np.log10(onset_envelope(y, sr, p).power[loud] + 1e-12)
    before = 10 * np.log10(onset_envelope(mode, sr, p).power[loud] + 1e-12)
    assert np.abs(level[f0 - 2:f0 + 12] - before[f0 - 2:f0 + 12]).max() < 1.5
    # the features: version 1's, then the deviation of each band group on the patch's frames
    y = y + noise * 0.01
    e = onset_envelope(y, sr, p)
    idx1, _, _, f1 = onsets.candidates(n, e.env, e.power, e.background, e.n_fft, e.hop, p, 1)
    idx4, _, _, f4 = onsets.candidates(n, e.env, e.power, e.background, e.n_fft, e.hop, p, 4, y=y, sr=sr)
    assert len(idx4) and np.array_equal(idx1, idx4)
    assert f4.patch.shape[1:] == (M.LAYOUTS[4][0], M.BEFORE + M.AFTER + 1)
    assert np.array_equal(f4.patch[:, :M.BANDS + 1], f1.patch) and np.array_equal(f4.scalars, f1.scalars)
    dy = phase_deviation(y, sr, p)
    groups = np.linspace(0, dy.shape[0], M.BANDS + 1).astype(int)
    g = np.clip(dy[groups[3]:groups[4]].mean(axis=0), *M.DEVIATION_DB)
    assert np.allclose(f4.patch[0, M.BANDS + 1 + 3, M.BEFORE], g[idx4[0]])
    with pytest.raises(AudioError, match="reads the signal"):
        onsets.candidates(n, e.env, e.power, e.background, e.n_fft, e.hop, p, 4)
    # detection computes it from the envelope's own STFT (block by block), and only on the frames
    # of the candidates' patches: the same values there, and the same envelope; so does the plain form
    for plain in (False, True):
        (env, power, background, _, _), kept = onsets._envelope(y, sr, p, plain, deviation=True)
        assert np.array_equal(onsets.deviation_db(kept), dy)
        plain_e = onset_envelope(y, sr, p, plain)
        assert np.array_equal(env, plain_e.env) and np.array_equal(power, plain_e.power)
        assert np.array_equal(background, plain_e.background)
        for sel in (slice(None), slice(0, 1), slice(-1, None)):
            some = idx4[sel]
            need = M.patch_frames(some, len(env))
            assert need.any() and (len(some) > 1 or not need.all())
            assert np.array_equal(onsets.deviation_db(kept, need)[:, need], dy[:, need])
            assert not onsets.deviation_db(kept, need)[:, ~need].any()  # 0 where not needed, as it was
            # the group means are taken on every frame, then gathered: the gather-first means' bits
            frames = np.clip(some[:, None] + np.arange(-M.BEFORE, M.AFTER + 1), 0, dy.shape[1] - 1)
            first = np.stack([dy[:, frames][a:b].mean(axis=0) for a, b in zip(groups[:-1], groups[1:])], axis=1)
            assert np.array_equal(M.deviation_patch(dy, some).view(np.uint32),
                                  np.clip(first, *M.DEVIATION_DB).astype(np.float32).view(np.uint32))
            lazy = M.features(e.env, e.power, e.background, e.n_fft, some, np.ones(len(some)), np.ones(len(some)),
                              p.lag, 4, plain, deviation=onsets.deviation_db(kept, need))
            full = M.features(e.env, e.power, e.background, e.n_fft, some, np.ones(len(some)), np.ones(len(some)),
                              p.lag, 4, plain, deviation=dy)
            assert np.array_equal(lazy.patch, full.patch)
