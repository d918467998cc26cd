"""The leave-one-source-out benchmark's parts (benchmarks/onsets_loso.py, onset_scenes.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import require_system

from zrob_imrl import detect_onsets

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
SR = 44100


def test_tail_level_of_a_rebound_against_the_tail():
    onset_scenes = pytest.importorskip("onset_scenes")
    a = np.ones(SR // 10, np.float32)
    # a stroke sounding alone, and one sounding as loud as the other's tail: 0 dB
    lv = onset_scenes.tail_levels([(0, a), (2000, a)], SR, SR)
    assert lv[1] == pytest.approx(0.0, abs=1e-6)
    # at half the amplitude: -6 dB
    lv = onset_scenes.tail_levels([(0, a), (2000, 0.5 * a)], SR, SR)
    assert lv[1] == pytest.approx(-6.02, abs=0.01)


def test_source_scenes_label_rebounds_and_add_clicks_only_before_primaries():
    onset_scenes = pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    samples = onset_scenes.source_samples("Millo2", SR)
    clean = onset_scenes.make_source_scene(5, samples, "clean", SR, 2.0)
    clicks = onset_scenes.make_source_scene(5, samples, "clicks", SR, 2.0)
    np.testing.assert_array_equal(clean.onsets, clicks.onsets)
    assert clean.rebound.any() and not clean.rebound.all()
    assert np.all(np.isnan(clean.tail_db[~clean.rebound])) and np.all(np.isfinite(clean.tail_db[clean.rebound]))
    d = np.abs(clicks.audio - clean.audio)
    first = np.nonzero(d > 1e-6)[0][0] / SR
    assert first < clean.onsets[0]  # a click before the first primary (3-15 ms)
    assert clean.onsets[0] - first <= 0.016


def test_clips_without_strokes_and_the_sources():
    onset_scenes = pytest.importorskip("onset_scenes")
    for kind in onset_scenes.NUISANCES:
        y = onset_scenes.make_nuisance(0, kind, SR, 1.0)
        assert len(y) == SR and (kind == "silence") == (not np.any(y))
    with pytest.raises(ValueError):
        onset_scenes.make_nuisance(0, "applause")
    # the clicks over a floor are the same clicks, with white noise 50-70 dB under full scale
    clicks, floor = (onset_scenes.make_nuisance(3, k, SR, 1.0) for k in ("clicks", "clicks_noise"))
    rest = floor - clicks
    assert -70 <= 20 * np.log10(np.std(rest)) <= -50 and np.max(np.abs(rest)) < 0.02 < np.max(np.abs(clicks))
    if onset_scenes.available():  # every recorded hit of the benchmark and of training is in one source
        hydrogen = set(onset_scenes.sample_paths(tuple(onset_scenes.SNARE_GLOBS + onset_scenes.TRAIN_GLOBS)))
        in_sources = [set(onset_scenes.sample_paths(g)) for g in onset_scenes.SOURCES.values()]
        assert hydrogen == set.union(*in_sources) and sum(map(len, in_sources)) == len(hydrogen)


def test_a_fold_model_trains_on_the_other_sources_and_detects(tmp_path):
    """A tiny fold end to end: two sources' training candidates, a model of each feature
    version, the detector with it in place of the shipped one."""
    pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    import onsets_loso as L

    from zrob_imrl.audio.onset_model import default_model

    shipped = default_model()
    sc = L.S.make_source_scene(1, L.S.source_samples("Millo1", SR), "clean", SR, 1.0)
    for version in sorted(L.M.LAYOUTS):
        blocks = dict(L.source_block((name, range(k * 10, k * 10 + 2), 3, version, L.M.BEFORE))
                      for k, name in enumerate(["Millo1", "VariBreaks"]))
        assert all(b[0].shape[1] == L.M.LAYOUTS[version][0] for b in blocks.values())
        model = L.fold_model(blocks, "Millo1", 1, version)
        assert model.version == version
        times, cpu = L.detect_with(model, sc.audio)
        assert cpu >= 0.0 and np.all(np.diff(times) > 0)
    # another network size (--hidden, --units): the numpy model runs it from its weights' shapes
    model = L.fold_model(blocks, "Millo1", 1, max(L.M.LAYOUTS), hidden=8, units=12)
    assert model.w["c1_weight"].shape[0] == 8 and model.w["f1_weight"].shape[0] == 12
    times, _ = L.detect_with(model, sc.audio)
    assert np.all(np.diff(times) > 0)
    # a patch that reaches 48 frames back (--before 48): trained on it, detecting with it
    long = dict(L.source_block((name, range(k * 10, k * 10 + 2), 3, 4, 48))
                for k, name in enumerate(["Millo1", "VariBreaks"]))
    assert all(b[0].shape[2] == 48 + L.M.AFTER + 1 for b in long.values())
    model = L.fold_model(long, "Millo1", 1, 4, before=48)
    assert model.before == 48 and np.all(np.diff(L.detect_with(model, sc.audio)[0]) > 0)
    # the shipped model is back afterwards
    assert default_model() is shipped
    assert len(detect_onsets(sc.audio, SR)) >= 1


def test_swelling_tails_leave_the_attack_and_stay_within_their_depth():
    """Training recipe 4's tails (onset_scenes._tail_swells): the first 8 ms as they were,
    the rest scaled by at most 6 dB either way, and not all by the same gain."""
    onset_scenes = pytest.importorskip("onset_scenes")
    rng = np.random.default_rng(3)
    a = rng.standard_normal(int(0.4 * SR)).astype(np.float32)
    for seed in range(20):
        b = onset_scenes._tail_swells(a, np.random.default_rng(seed), SR)
        head = int(0.008 * SR)
        assert np.array_equal(b[:head], a[:head])
        gain_db = 20 * np.log10(np.abs(b[head:]) / np.abs(a[head:]))
        assert gain_db.max() <= 6.0 + 1e-4 and gain_db.min() >= -6.0 - 1e-4
        assert gain_db.max() - gain_db.min() > 1.0


def test_band_swells_move_only_their_part_of_the_spectrum():
    """Training recipe 5's tails (onset_scenes._swell_band): the first 8 ms as they were,
    and what changed lies in the swollen part of the spectrum, above or below the
    crossover, not in the other."""
    onset_scenes = pytest.importorskip("onset_scenes")
    rng = np.random.default_rng(4)
    a = rng.standard_normal(int(0.4 * SR)).astype(np.float32)
    f = np.fft.rfftfreq(len(a), 1.0 / SR)
    for seed, (fc, high) in enumerate([(3000.0, True), (800.0, False), (5000.0, True), (500.0, False)]):
        b = onset_scenes._swell_band(a, np.random.default_rng(seed), SR, fc, high)
        head = int(0.008 * SR)
        assert np.array_equal(b[:head], a[:head])
        d = np.abs(np.fft.rfft((b - a).astype(np.float64))) ** 2
        inside = (f > fc * 2 ** 0.5) if high else (f < fc / 2 ** 0.5)
        outside = (f < fc / 2 ** 0.5) if high else (f > fc * 2 ** 0.5)
        assert d[inside].sum() > 1.0  # it did swell
        assert d[outside].sum() < 0.01 * d[inside].sum()
        # the swollen part moved by at most its depth: 6 dB
        assert np.abs(b - a).max() <= (10 ** (6 / 20) - 1) * np.abs(a).max() * 1.5


def test_wire_buzz_leaves_the_attack_and_keeps_the_tail_near_its_peak():
    """Training recipe 6's tails (onset_scenes._wire_buzz): nothing before the envelope
    starts (2 ms after the onset at the earliest), a noise at its loudest 3-14 dB under the
    hit that keeps a fast-decaying hit's tail far higher than it was at 35-50 ms, and a
    different noise for every draw."""
    onset_scenes = pytest.importorskip("onset_scenes")
    rng = np.random.default_rng(5)
    pre, n = int(0.01 * SR), int(0.4 * SR)
    t = np.arange(n - pre) / SR
    a = np.zeros(n, np.float32)
    a[pre:] = (rng.standard_normal(n - pre) * np.exp(-t / 0.008)).astype(np.float32)  # 14 dB down in 30 ms
    frame = int(0.005 * SR)

    def level(x, ms):  # the 5 ms frame at ``ms`` after the onset, dB under the loudest
        e = np.sqrt((x[pre:pre + 20 * frame].astype(np.float64).reshape(-1, frame) ** 2).mean(1))
        return 20 * np.log10(e[ms // 5] / e.max())

    outs = []
    for seed in range(12):
        b = onset_scenes._wire_buzz(a, pre, np.random.default_rng(seed), SR)
        assert np.array_equal(b[:pre + int(0.002 * SR)], a[:pre + int(0.002 * SR)])
        buzz = (b - a).astype(np.float64)
        peak = onset_scenes._peak_rms(buzz, frame) / onset_scenes._peak_rms(a, frame)
        assert -14.1 <= 20 * np.log10(peak) <= -2.9
        assert level(b, 40) > level(a, 40) + 10.0
        outs.append(buzz)
    assert not np.allclose(outs[0], outs[1])


def test_recipe_6_scenes_are_recipe_5_scenes_with_buzz_on_some_strokes():
    """The same strokes at the same times as recipe 5 would not be drawn (the buzz takes
    random numbers), but every recipe-6 scene keeps recipe 5's labels' kind: strokes and
    rebounds, and each scene is reproducible from its seed."""
    onset_scenes = pytest.importorskip("onset_scenes")
    if not onset_scenes.available():
        pytest.skip("hydrogen-drumkits not installed")
    y1, t1 = onset_scenes.make_training_scene(7, SR, recipe=6)
    y2, t2 = onset_scenes.make_training_scene(7, SR, recipe=6)
    y5, _ = onset_scenes.make_training_scene(7, SR, recipe=5)
    assert np.array_equal(y1, y2) and np.array_equal(t1, t2)
    assert not np.array_equal(y1, y5)
    assert len(t1) > 0 and np.all(np.diff(t1) > 0)


def test_recipe_7_is_recipe_1_with_servo_clicks_alone():
    """Recipe 7 (the shipped model's) adds only recipe 3's scenes of servo clicks alone to
    recipe 1: some scenes are clicks and no stroke, which recipe 1 never makes, and every
    other keeps recipe 1's rebounds, 30-85 ms after the stroke before (recipe 2's reach
    25-90 ms), with groups 150 ms or more apart."""
    onset_scenes = pytest.importorskip("onset_scenes")
    if not onset_scenes.available():
        pytest.skip("hydrogen-drumkits not installed")
    R = onset_scenes.RECIPES
    assert R[7] == {"alone"} and R[3] == R[2] | {"alone"} and R[1] == frozenset()
    hits = onset_scenes.training_samples(SR)
    alone = {1: 0, 7: 0}
    gaps = []
    for seed in range(40):
        for recipe in (1, 7):
            y, t = onset_scenes.make_training_scene(seed, SR, samples=hits, recipe=recipe)
            if len(t) == 0:
                alone[recipe] += 1
                assert np.max(np.abs(y)) > 0.001                  # clicks, not silence
            elif recipe == 7:
                gaps += list(np.diff(t))
    assert alone[1] == 0 and 2 <= alone[7] <= 12
    g = np.array(gaps)
    assert np.all(((g >= 0.030) & (g <= 0.085)) | (g >= 0.15)) and np.sum(g <= 0.085) > 50
    unknown = max(R) + 1
    with pytest.raises(ValueError, match=f"no training recipe {unknown}"):
        onset_scenes.make_training_scene(0, SR, samples=hits, recipe=unknown)


def test_a_drum_no_kit_has_changes_the_size_the_tails_decay_and_the_body():
    """Recipe 10's drums (onset_tuning.as_drum): the hit itself at speed 1 and no change; the
    onset moved with the speed; the tail's level d dB per 100 ms up or down from 8 ms after the
    onset, lifted by 12 dB at most; a body resonance that lifts its band by its gain."""
    from zrob_imrl.audio.onset_tuning import DRUM_TAIL_MAX_DB, Drum, as_drum

    rng = np.random.default_rng(0)
    n, pre = SR // 2, 200
    t = np.arange(n) / SR
    a = (rng.standard_normal(n) * np.exp(-np.maximum(t - pre / SR, 0) / 0.08) * (np.arange(n) >= pre)).astype(np.float32)

    def level(x, p, at):  # dB of 10 ms from ``at`` s after the onset
        i = p + int(at * SR)
        return 10 * np.log10(np.mean(x[i: i + 441].astype(np.float64) ** 2))

    same, p = as_drum(a, pre, Drum(1.0, 0.0, 0.0, 0.0, 1.0), SR)
    assert p == pre
    np.testing.assert_allclose(same, a[:-1] / np.abs(a).max(), rtol=1e-6, atol=1e-7)
    for d in (-6.0, 6.0):
        b, p = as_drum(a, pre, Drum(1.0, d, 0.0, 0.0, 1.0), SR)
        change = (level(b, p, 0.108) - level(b, p, 0.008)) - (level(a, pre, 0.108) - level(a, pre, 0.008))
        assert change == pytest.approx(d, abs=0.2)
    b, p = as_drum(a, pre, Drum(1.0, 8.0, 0.0, 0.0, 1.0), SR)
    lifted = (level(b, p, 0.4) - level(b, p, 0.0)) - (level(a, pre, 0.4) - level(a, pre, 0.0))
    assert lifted == pytest.approx(DRUM_TAIL_MAX_DB, abs=0.3)         # not the 31 dB of 8 dB / 100 ms
    b, p = as_drum(a, pre, Drum(0.8, 0.0, 0.0, 0.0, 1.0), SR)
    assert p == round(pre / 0.8) and len(b) == pytest.approx(n / 0.8, abs=2)
    noise = rng.standard_normal(SR).astype(np.float32)
    b, _ = as_drum(noise, 0, Drum(1.0, 0.0, 500.0, 8.0, 3.0), SR)
    f = np.fft.rfftfreq(len(b), 1 / SR)

    def band(x, lo, hi):
        X = np.abs(np.fft.rfft(x.astype(np.float64))) ** 2
        return 10 * np.log10(X[(f >= lo) & (f < hi)].mean())

    lift = (band(b, 480, 520) - band(b, 4000, 6000)) - (band(noise[:-1], 480, 520) - band(noise[:-1], 4000, 6000))
    assert lift == pytest.approx(8.0, abs=1.0)


def test_recipe_10_is_recipe_7_with_groups_played_on_drums_no_kit_has():
    """Recipe 10 scenes: reproducible from their seed, strokes and rebounds as recipe 7's (30-85
    ms apart, groups 150 ms or more apart), other audio than recipe 7's scene of the seed."""
    onset_scenes = pytest.importorskip("onset_scenes")
    if not onset_scenes.available():
        pytest.skip("hydrogen-drumkits not installed")
    assert onset_scenes.RECIPES[10] == onset_scenes.RECIPES[7] | {"drums"}
    hits = onset_scenes.training_samples(SR)
    gaps, differ = [], 0
    for seed in range(12):
        y, t = onset_scenes.make_training_scene(seed, SR, samples=hits, recipe=10)
        y2, t2 = onset_scenes.make_training_scene(seed, SR, samples=hits, recipe=10)
        assert np.array_equal(y, y2) and np.array_equal(t, t2)
        y7, _ = onset_scenes.make_training_scene(seed, SR, samples=hits, recipe=7)
        differ += len(t) > 0 and not np.array_equal(y, y7)
        gaps += list(np.diff(t))
    g = np.array(gaps)
    assert differ >= 8 and np.all(((g >= 0.030) & (g <= 0.085)) | (g >= 0.15))


def test_recipe_11_is_recipe_10_with_the_tails_decay_as_recorded():
    """Recipe 11 draws recipe 10's drums but leaves every tail's decay as recorded: the same
    strokes at the same times, other audio; its drums are recipe 10's with ``decay_db`` 0."""
    onset_scenes = pytest.importorskip("onset_scenes")
    if not onset_scenes.available():
        pytest.skip("hydrogen-drumkits not installed")
    from zrob_imrl.audio.onset_tuning import new_drum

    assert onset_scenes.RECIPES[11] == onset_scenes.RECIPES[10] | {"recorded decay"}
    for seed in range(20):
        a, b = new_drum(np.random.default_rng(seed)), new_drum(np.random.default_rng(seed), decay=False)
        assert b.decay_db == 0.0 and a.decay_db != 0.0 and a._replace(decay_db=0.0) == b
    hits = onset_scenes.training_samples(SR)
    for seed in range(4):
        (y10, t10), (y11, t11) = (onset_scenes.make_training_scene(seed, SR, samples=hits, recipe=r) for r in (10, 11))
        np.testing.assert_array_equal(t10, t11)
        assert len(t10) == 0 or not np.array_equal(y10, y11)


def test_a_synthesized_snare_starts_at_its_onset_decays_and_each_hit_is_another():
    """Recipe 12's electronic snare: silent until 2 ms in (where the scenes place the onset),
    peak 1, its tail at least 8 dB under its attack 300 ms on and faded to nothing at the end;
    a second hit of the same snare is other audio at about the same level (each is peak-normalised,
    as the recorded hits are, so the noise's own peaks move it by a few dB)."""
    from zrob_imrl.audio.onset_tuning import SYNTH_LENGTH, new_synth_snare, synth_snare

    for seed in range(20):
        rng = np.random.default_rng(seed)
        snare = new_synth_snare(rng)
        a, pre = synth_snare(snare, rng, SR)
        b, pre_b = synth_snare(snare, rng, SR)
        assert pre == pre_b == int(0.002 * SR) and len(a) == len(b) == int(SYNTH_LENGTH * SR)
        assert a.dtype == np.float32 and np.all(a[:pre] == 0) and np.abs(a).max() == 1.0 and a[-1] == 0

        def db(x, t0, t1):
            return 10 * np.log10(np.mean(x[pre + int(t0 * SR): pre + int(t1 * SR)] ** 2))

        assert db(a, 0.300, 0.350) < db(a, 0.0, 0.020) - 8
        assert not np.array_equal(a, b) and abs(db(a, 0.0, 0.020) - db(b, 0.0, 0.020)) < 6


def test_recipe_12_is_recipe_10_with_a_quarter_of_the_groups_on_an_electronic_snare(monkeypatch):
    """Recipe 12's scenes: about a quarter of the strokes are synthesized hits (every stroke of
    such a group), the rest as recipe 10 plays them; reproducible from their seed."""
    onset_scenes = pytest.importorskip("onset_scenes")
    if not onset_scenes.available():
        pytest.skip("hydrogen-drumkits not installed")
    assert onset_scenes.RECIPES[12] == onset_scenes.RECIPES[10] | {"synth"}
    hits = onset_scenes.training_samples(SR)
    played = []
    real = onset_scenes.synth_snare
    monkeypatch.setattr(onset_scenes, "synth_snare", lambda *a, **k: played.append(1) or real(*a, **k))
    n = 0
    for seed in range(30):
        y, t = onset_scenes.make_training_scene(seed, SR, samples=hits, recipe=12)
        y2, t2 = onset_scenes.make_training_scene(seed, SR, samples=hits, recipe=12)
        assert np.array_equal(y, y2) and np.array_equal(t, t2)
        n += len(t)
    assert n > 200 and 0.15 < len(played) / (2 * n) < 0.35


def _zero_run(y: np.ndarray) -> int:
    """The longest run of exact zeros in ``y`` (digital silence)."""
    z = np.concatenate([[0], (y == 0).astype(np.int8), [0]])
    edges = np.flatnonzero(np.diff(z))
    return int((edges[1::2] - edges[::2]).max()) if len(edges) else 0


def test_recipe_8_is_recipe_7_with_every_click_scene_over_a_noise_floor():
    """Recipe 8 changes only recipe 7's scenes of clicks alone: none is in digital silence
    (half of recipe 7's are, docs/onsets.md "Digital silence"); every scene with strokes is
    recipe 7's, sample for sample."""
    onset_scenes = pytest.importorskip("onset_scenes")
    if not onset_scenes.available():
        pytest.skip("hydrogen-drumkits not installed")
    assert onset_scenes.RECIPES[8] == onset_scenes.RECIPES[7] | {"floored"}
    hits = onset_scenes.training_samples(SR)
    silent = {7: 0, 8: 0}
    alone = 0
    for seed in range(40):
        (y7, t7), (y8, t8) = (onset_scenes.make_training_scene(seed, SR, samples=hits, recipe=r) for r in (7, 8))
        if len(t7):
            np.testing.assert_array_equal(y7, y8)
            np.testing.assert_array_equal(t7, t8)
            continue
        alone += 1
        assert len(t8) == 0
        silent[7] += _zero_run(y7) >= 441
        silent[8] += _zero_run(y8) >= 441
    assert alone >= 2 and silent[7] >= 1 and silent[8] == 0


def test_recipe_9_is_recipe_7_as_the_detector_hears_it():
    """Recipe 9: recipe 7's scenes, those in digital silence over the detector's noise floor
    (``onsets.with_noise_floor``), the others sample for sample; the true onsets the same."""
    onset_scenes = pytest.importorskip("onset_scenes")
    if not onset_scenes.available():
        pytest.skip("hydrogen-drumkits not installed")
    from zrob_imrl.audio.onsets import with_noise_floor

    assert onset_scenes.RECIPES[9] == onset_scenes.RECIPES[7] | {"heard"}
    hits = onset_scenes.training_samples(SR)
    floored = 0
    for seed in range(20):
        (y7, t7), (y9, t9) = (onset_scenes.make_training_scene(seed, SR, samples=hits, recipe=r) for r in (7, 9))
        np.testing.assert_array_equal(t7, t9)
        np.testing.assert_array_equal(y9, with_noise_floor(y7, SR))
        floored += _zero_run(y7) >= 441
        assert _zero_run(y9) < 441
    assert floored >= 2


def test_unmatched_detections_are_binned_by_their_delay_after_the_last_true_onset():
    """Where the extra onsets come from: a detection 40 ms after a stroke lands in 25-50 ms,
    one before every stroke in 'later or none', and the matched ones are not counted."""
    pytest.importorskip("onset_scenes")
    import onsets_loso as L

    ref = np.array([0.5, 1.0])
    est = np.array([0.2, 0.501, 0.54, 1.0, 1.07, 1.6])
    found, _, extra = L.match(ref, est)
    assert found.all() and list(extra) == [0.2, 0.54, 1.07, 1.6]
    d = L.extra_delays(ref, extra)
    assert d[0] == np.inf and d[1:] == pytest.approx([0.04, 0.07, 0.6])
    assert list(np.searchsorted(L.EXTRA_BINS, d)) == [4, 1, 2, 4]


def test_every_hit_that_a_scene_calls_one_stroke_is_one_stroke():
    """No training, benchmark or source hit strikes again (onset_scenes.restrikes): a scene
    labels each placed hit as one onset, so a roll's later strokes would be counted as
    extra detections in a test scene and taught as no strokes in training.  BJA Pacific's
    "Snare Roll" files (SN3_*) do strike again, and are left out."""
    require_system("hydrogen")
    onset_scenes = pytest.importorskip("onset_scenes")
    globs = sorted(set(onset_scenes.TRAIN_GLOBS) | set(onset_scenes.SNARE_GLOBS)
                   | {g for v in onset_scenes.SOURCES.values() for g in v})
    hits = onset_scenes.load_samples(SR, globs=tuple(globs)) + onset_scenes.soundfont_samples(SR)
    assert len(hits) > 50
    struck_again = [h.name for h in hits if len(onset_scenes.restrikes(h.audio[h.pre:], SR))]
    assert struck_again == []
    rolls = onset_scenes.load_samples(SR, globs=onset_scenes.ROLL_GLOBS)
    assert len(rolls) == 4 and all(len(onset_scenes.restrikes(h.audio[h.pre:], SR)) for h in rolls)


def test_each_source_gets_the_threshold_the_other_sources_folds_choose(capsys):
    """bench_onsets --min-prob: the held-out threshold line scores each source at the min_prob
    with the best F1 over the *other* sources' scenes, never its own."""
    pytest.importorskip("onset_scenes")
    import onsets_loso as L

    def tally(tp: int) -> "L.Tally":
        t = L.Tally()
        t.n_ref = t.n_est = 10
        t.tp = tp
        return t

    # F1 of A, B, C: at 0.5 (the default) 0.8, 0.9, 0.5; at 0.4 1.0, 0.6, 1.0
    by_q = {0.5: ({("A", "clean"): tally(8), ("B", "clean"): tally(9), ("C", "clean"): tally(5)}, {"C": 1}),
            0.4: ({("A", "clean"): tally(10), ("B", "clean"): tally(6), ("C", "clean"): tally(10)}, {"B": 2})}
    total = L.held_out(by_q, ["A", "B", "C"])
    # A: B and C give 0.7 at 0.5, 0.8 at 0.4; B: A and C 0.65 / 1.0; C: A and B 0.85 / 0.8
    assert (total.tp, total.n_ref, total.n_est) == (10 + 6 + 5, 30, 30)
    out = capsys.readouterr().out
    assert "(A 0.4, B 0.4, C 0.5): F1 0.700" in out and "detections without strokes 3" in out


def test_an_ensemble_is_a_model_of_its_members():
    """bench_onsets --ensemble K: the fold's detector is the K models as one
    (``OnsetModel.combine``); two copies of the shipped model detect what it detects."""
    pytest.importorskip("onset_scenes")
    import onsets_loso as L

    from zrob_imrl.audio import onset_model as M

    shipped = M.default_model()
    ens = M.OnsetModel.combine([shipped, shipped])
    y = np.zeros(44100, np.float32)
    y[11025:11025 + 2000] = np.exp(-np.arange(2000) / 300.0) * np.sin(np.arange(2000) * 0.7)
    assert ens.version == shipped.version and ens.min_prob == shipped.min_prob
    assert len(L.detect_with(shipped, y)[0]) and np.array_equal(L.detect_with(ens, y)[0], L.detect_with(shipped, y)[0])


def test_calibration_is_on_one_recording_of_a_drum_and_scored_on_its_other_recordings():
    """``--calibrate``: the stand-in plays one recording of the largest group of one drum's
    strokes on the head (not rim shots); the scores are on that group's other recordings."""
    pytest.importorskip("onset_scenes")
    import onsets_loso as L

    assert L.stroke_group("Snare-3.wav") == L.stroke_group("Snare-0.wav") == "Snare"
    assert L.stroke_group("PearlSnare-Softest.wav") == L.stroke_group("PearlSnare-Hard.wav") == "PearlSnare"
    assert L.stroke_group("SnareRim-0.wav") != "Snare" and L.stroke_group("EE_Snare_Ring.flac") != "EE_Snare"
    names = ["SnareRim-0.wav", "SnareRim-1.wav", "SnareRim-2.wav", "Snare-1.wav", "Snare-0.wav", "Other-0.wav"]
    samples = tuple(L.S.Sample(n, np.zeros(4, np.float32), 0) for n in names)
    chosen, rest = L.calibration_split(samples)
    assert chosen.name == "Snare-1.wav" and [s.name for s in rest] == ["Snare-0.wav"]
    # a drum heard once: scored on that recording (other scenes of it)
    chosen, rest = L.calibration_split(samples[-1:])
    assert rest == (chosen,)
    # the kit's own instruments, where it names them, say which recordings are one drum
    kit = {"Snare-1.wav": "Jazz", "Snare-0.wav": "Rock", "Other-0.wav": "Rock", "SnareRim-0.wav": "Rock"}
    assert L.stroke_group("Snare-1.wav", kit) == "Jazz" and L.stroke_group("Snare-9.wav", kit) == "Snare"
    chosen, rest = L.calibration_split(samples, kit)
    assert chosen.name == "Snare-0.wav" and [s.name for s in rest] == ["Other-0.wav"]   # rim shots not among them


def test_the_layered_split_plays_every_other_layer_and_tests_on_the_rest():
    """``--calibration-layers``: the drum's head strokes in the order of their layers' lowest
    velocity (not their names), the 1st, 3rd, ... played and the 2nd, 4th, ... tested; "one"
    plays the middle of the played ones and tests on the same; a tested recording that is a
    played one at another gain is not tested; a drum recorded once is both."""
    onset_scenes = pytest.importorskip("onset_scenes")
    import onsets_loso as L

    rng = np.random.default_rng(0)
    noise = {n: rng.standard_normal(4410).astype(np.float32) for n in "ABCDE"}
    names = {"Hard": "A", "Hardest": "B", "Med": "C", "Soft": "D", "Softest": "E"}
    samples = tuple(onset_scenes.Sample(f"Sn-{n}.wav", noise[k], 0) for n, k in names.items())
    kit = {s.name: "Snare" for s in samples}
    vel = {"Sn-Softest.wav": 0.0, "Sn-Soft.wav": 0.2, "Sn-Med.wav": 0.4, "Sn-Hard.wav": 0.6, "Sn-Hardest.wav": 0.8}
    played, tested = L.layered_split(samples, kit, vel, "all")
    assert [s.name for s in played] == ["Sn-Softest.wav", "Sn-Med.wav", "Sn-Hardest.wav"]
    assert [s.name for s in tested] == ["Sn-Soft.wav", "Sn-Hard.wav"]
    one, tested_one = L.layered_split(samples, kit, vel, "one")
    assert [s.name for s in one] == ["Sn-Med.wav"] and tested_one == tested
    # "Soft" is "Med" at half the gain: it would be heard, so it is not tested
    same = tuple(onset_scenes.Sample(s.name, 0.5 * noise["C"], 0) if s.name == "Sn-Soft.wav" else s for s in samples)
    assert [s.name for s in L.layered_split(same, kit, vel, "all")[1]] == ["Sn-Hard.wav"]
    once = samples[:1]
    assert L.layered_split(once, {once[0].name: "Snare"}, vel, "all") == (once, once)


def test_the_kits_instruments_group_their_layers():
    onset_scenes = pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    kit = onset_scenes.kit_instruments("VariBreaks")
    assert len({kit[n] for n in ("VP Snare 1.flac", "VP Snare 2.flac", "VP Snare 3.flac")}) == 3
    kit = onset_scenes.kit_instruments("Forzee")
    assert kit["Snare-0.wav"] == kit["Snare-4.wav"] != kit["SnareRim-0.wav"]
    assert onset_scenes.kit_instruments("FluidR3") == {}
    # the layers' order is the kit's velocities, not the names' ("Hard" sorts before "Soft")
    vel = onset_scenes.kit_velocities("BlackPearl")
    order = ["PearlSnare-Softest.wav", "PearlSnare-Soft.wav", "PearlSnare-Med.wav", "PearlSnare-Hard.wav"]
    assert [vel[n] for n in order] == sorted(vel[n] for n in order)
    assert onset_scenes.kit_velocities("FluidR3") == {}


def test_folds_saved_by_two_runs_merge_into_the_one_runs_report(tmp_path):
    """``--save`` and ``--merge``: the sources split between two runs (``--only``) give the
    report of one run over both, line for line (timings aside)."""
    pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    import argparse
    import contextlib
    import io

    import onsets_loso as L

    def run(only, save=None):
        args = argparse.Namespace(only=only, exclude=None, recipe=5, features=1, train_scenes=2, epochs=1,
                                  test_scenes=1, duration=1.0, hidden=None, units=None, min_prob=[0.4],
                                  workers=1, ensemble=1, extra_drums=False, calibrate=False, save=save)
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            code = L.main(args) if only else L.merge(save)
        return code, [line for line in buf.getvalue().splitlines()
                      if " done, " not in line and "CPU ms" not in line and not line.startswith("bench_onsets")
                      and "saved to" not in line]

    code, whole = run(["Millo1", "VariBreaks"])
    run(["VariBreaks"], str(tmp_path / "b.pkl"))
    run(["Millo1"], str(tmp_path / "a.pkl"))
    merged_code, merged = run(None, [str(tmp_path / "b.pkl"), str(tmp_path / "a.pkl")])
    assert merged == whole and merged_code == code
    assert any(line.strip().startswith("Millo1") for line in whole) and any("min_prob 0.4" in line for line in whole)


def test_fold_models_kept_in_a_directory_are_read_back_and_give_the_same_report(tmp_path):
    """``--models DIR``: the second run of the same folds trains nothing (no training
    candidates are made) and reports the same figures; another training setting is
    another file."""
    pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    import argparse
    import contextlib
    import io
    from unittest import mock

    import onsets_loso as L

    def run(epochs, models, seed=0):
        args = argparse.Namespace(only=["Millo1"], exclude=None, recipe=5, features=1, train_scenes=2, epochs=epochs,
                                  test_scenes=1, duration=1.0, hidden=None, units=None, min_prob=None,
                                  workers=1, ensemble=1, extra_drums=False, calibrate=False, models=models, seed=seed)
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            code = L.main(args)  # 1: a tiny fold misses the targets
        return code, [line for line in buf.getvalue().splitlines()
                if " done, " not in line and "CPU ms" not in line and not line.startswith("bench_onsets")]

    first = run(1, str(tmp_path))
    assert len(list(tmp_path.glob("Millo1-*.npz"))) == 1
    with mock.patch.object(L, "source_block", side_effect=AssertionError("trained again")):
        assert run(1, str(tmp_path)) == first
    run(2, str(tmp_path))
    assert len(list(tmp_path.glob("Millo1-*.npz"))) == 2
    # --seed S: another training seed is another model (other weights), the ensemble's from S on
    run(1, str(tmp_path), seed=1)
    files = sorted(tmp_path.glob("Millo1-*.npz"), key=lambda f: f.stat().st_mtime)
    assert len(files) == 3
    a, b = (np.load(f) for f in (files[0], files[2]))
    assert not np.array_equal(a["c1_weight"], b["c1_weight"])
    assert list(L.fold_seeds(argparse.Namespace(seed=2, ensemble=3))) == [2, 3, 4]
    assert list(L.fold_seeds(argparse.Namespace(ensemble=1))) == [0]
    # --before: another look-back is another file; the shipped one's keeps the name it always had
    ns = argparse.Namespace(train_scenes=240, epochs=15, hidden=None, units=None)
    key = L.model_key("Millo1", ["Millo1", "VariBreaks"], ns, 10, 4, 0)
    assert key == "Millo1-" + __import__("hashlib").sha256(
        repr(("Millo1", ["Millo1", "VariBreaks"], 10, 4, 240, 15, None, None, 0)).encode()).hexdigest()[:12] + ".npz"
    assert L.model_key("Millo1", ["Millo1", "VariBreaks"], argparse.Namespace(**vars(ns), before=24), 10, 4, 0) == key
    assert L.model_key("Millo1", ["Millo1", "VariBreaks"], argparse.Namespace(**vars(ns), before=48), 10, 4, 0) != key


def test_the_fresh_drum_is_one_drum_of_seven_layers_held_apart_from_every_source():
    """``onset_scenes.FRESH``: Millo_MultiLayered3's Snare Rock, seven velocity layers of one
    instrument; ``--fresh`` calibrates on its middle layer and tests on the other six. No
    source holds any of its files."""
    onset_scenes = pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    import onsets_loso as L

    hits = onset_scenes.source_samples("Millo3", SR)
    assert len(hits) == 7
    assert set(onset_scenes.kit_instruments("Millo3")[h.name] for h in hits) == {"Snare Rock"}
    chosen, rest = L.calibration_split(hits, onset_scenes.kit_instruments("Millo3"))
    assert chosen.name == "sd_04.flac" and len(rest) == 6 and chosen not in rest
    held = {p.resolve() for p in onset_scenes.sample_paths(tuple(g for gs in onset_scenes.SOURCES.values() for g in gs))}
    fresh = {p.resolve() for p in onset_scenes.sample_paths(onset_scenes.FRESH["Millo3"])}
    assert fresh and not fresh & held
    assert "Millo3" not in onset_scenes.SOURCES


def _primaries_found(scenes, model) -> float:
    from zrob_imrl.reward import match_times

    found = total = 0
    for sc in scenes:
        est = detect_onsets(sc.audio, SR, model=model).times
        hit = np.zeros(len(sc.onsets), dtype=bool)
        for i, _ in match_times(sc.onsets, est, 0.02).pairs:
            hit[i] = True
        found += int(hit[~sc.rebound].sum())
        total += int((~sc.rebound).sum())
    return found / total


def _electronic_scenes(condition: str):
    onset_scenes = pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    samples = onset_scenes.source_samples("ElectricEmpire", SR)
    return [onset_scenes.make_source_scene(seed, samples, condition, SR) for seed in range(3)]


def test_the_electronic_snare_is_heard_in_digital_silence_and_over_a_noise_floor():
    """The shipped model (recipe 7) finds every primary stroke of the electronic snare in
    digital silence, as over a noise floor, and so does the model shipped before."""
    from zrob_imrl.audio.onset_model import model_for

    for model in (model_for(""), model_for("shipped:1")):
        assert _primaries_found(_electronic_scenes("clean"), model) == 1.0
        assert _primaries_found(_electronic_scenes("noise20dB"), model) == 1.0


def test_without_the_noise_floor_the_shipped_model_dismisses_strokes_in_digital_silence(monkeypatch):
    """What the floor fixes (docs/onsets.md, "Digital silence"): between exact zeros, recipe 7
    takes most of the electronic snare's sharp attacks for servo clicks (4 of its 19 primaries
    found here)."""
    from zrob_imrl.audio import onsets
    from zrob_imrl.audio.onset_model import model_for

    monkeypatch.setattr(onsets, "with_noise_floor", lambda y, sr: y)
    assert _primaries_found(_electronic_scenes("clean"), model_for("")) < 0.5


def test_servo_clicks_alone_in_digital_silence_are_no_strokes():
    """Recipe 7 heard clicks alone in digital silence in training; over the floor it still calls
    none a stroke (the model before it, which never heard a click alone, calls most)."""
    onset_scenes = pytest.importorskip("onset_scenes")
    from zrob_imrl.audio.onset_model import model_for

    clips = [onset_scenes.make_nuisance(seed, "clicks", SR) for seed in range(4)]
    assert all(_zero_run(y) > SR // 100 for y in clips)              # digital silence between the clicks
    assert sum(len(detect_onsets(y, SR, model=model_for(""))) for y in clips) == 0
    assert sum(len(detect_onsets(y, SR, model=model_for("shipped:1"))) for y in clips) > 10


def test_a_given_model_is_scored_on_the_fresh_drum_and_nothing_is_trained(capsys):
    """``bench_onsets.py --fresh --model M``: M alone on the scenes ``--fresh`` scores, no fold
    trained; ``--model`` without ``--shipped`` or ``--fresh``, or a model that is none, is one
    line and exit 2."""
    pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    from unittest import mock

    import bench_onsets
    import onsets_loso as L

    small = ["--test-scenes", "1", "--duration", "1", "--exclude", "FluidR3"]
    with mock.patch.object(L, "source_block", side_effect=AssertionError("trained")):
        code = bench_onsets.main(["--fresh", "--model", "shipped:1", *small])
    out = capsys.readouterr().out
    assert code in (0, 1) and "the model shipped:1, tested on Millo3" in out
    assert any(line.strip().startswith("Millo3") for line in out.splitlines())
    for argv in (["--model", "shipped:1", *small], ["--fresh", "--model", "shipped:9", *small],
                 ["--threshold", "1.5", *small], ["--min-prob", "0.3", "0", *small]):
        assert bench_onsets.main(argv) == 2
        out = capsys.readouterr().out
        assert out.count("\n") == 1 and out.startswith("bench_onsets: ")


def test_the_click_gate_drops_a_click_and_keeps_every_recorded_stroke():
    """``--click-gate``: a servo click alone (in silence or over a floor 60 dB under it) rings
    out in under a millisecond and is dropped; every recorded hit of every source rings on and
    is kept, also with a click 3-15 ms before it; the gate runs inside ``detect_with``."""
    pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    from unittest import mock

    import onsets_loso as L
    from zrob_imrl.audio.onset_tuning import servo_click

    rng = np.random.default_rng(4)
    for floor in (0.0, 1e-3):
        y = floor * rng.standard_normal(SR).astype(np.float32)
        y[10000:10000 + int(0.004 * SR)] += servo_click(rng, SR)
        assert not L.not_clicks(y, np.array([10000 / SR]), -30.0).any()
    # a quiet click over a floor: its tail is the floor, 10-30 dB under its attack; the
    # attack test alone keeps it, the tail at the background drops it
    y = 1e-3 * rng.standard_normal(SR).astype(np.float32)
    y[10000:10000 + int(0.004 * SR)] += 0.02 * servo_click(rng, SR)
    at = np.array([10000 / SR])
    assert L.not_clicks(y, at, -30.0, np.inf).all() and not L.not_clicks(y, at, -12.0).any()
    hits = [s for n in L.S.SOURCES if n != "FluidR3" for s in L.S.drum_samples(n, SR)]
    assert len(hits) > 50
    for s in hits:
        y = np.zeros(SR, dtype=np.float32)
        start = 20000 - s.pre
        y[start:start + len(s.audio)] += 0.5 * s.audio[:SR - start]
        before = 20000 - int(rng.uniform(0.003, 0.015) * SR)
        y[before:before + int(0.004 * SR)] += 0.1 * servo_click(rng, SR)
        for below, over in ((-30.0, np.inf), (-12.0, 3.0)):
            assert L.not_clicks(y, np.array([20000 / SR, before / SR]), below, over).all(), s.name
    # detect_with applies it: the stroke's onset passes at -30 dB, none would at +100 dB
    model = L.M.default_model()
    with mock.patch.object(L, "CLICK_GATE", -30.0):
        assert len(L.detect_with(model, y)[0]) >= 1
    with mock.patch.object(L, "CLICK_GATE", 100.0), mock.patch.object(L, "CLICK_GATE_OVER", np.inf):
        assert len(L.detect_with(model, y)[0]) == 0
    assert len(L.not_clicks(y, np.zeros(0), -30.0)) == 0


def test_runs_of_several_training_seeds_are_summarised_with_a_t_test(tmp_path, capsys):
    """bench_onsets --across-seeds: each saved run's figures over its folds, then per target the
    seeds' mean, SD, 95 % interval and scipy's one-sample t-test against the target; status 0
    only if every mean meets its target, 2 and one line for runs not made alike."""
    pytest.importorskip("onset_scenes")
    import pickle

    from scipy import stats

    import onsets_loso as L

    def tally(n: int, est: int, tp: int, reb: tuple[int, int]) -> "L.Tally":
        t = L.Tally()
        t.n_ref, t.n_est, t.tp, t.reb = n, est, tp, list(reb)
        t.errs = [0.0004, 0.0006]
        return t

    def save(path, seed, clean_tp, reverb_tp, clicks=0, sources=("A", "B"), ensemble=1):
        results = {name: {"per": {(name, "clean"): tally(100, 100, clean_tp, (45, 50)),
                                  (name, "reverb"): tally(100, 100, reverb_tp, (46, 50))},
                          "cpu": [3.0, 4.0], "nuis": {"clicks": clicks}} for name in sources}
        with open(path, "wb") as f:
            pickle.dump({"results": results, "calibrating": False, "thresholds": (), "threshold": 0.3,
                         "seed": seed, "ensemble": ensemble}, f)
        return str(path)

    # F1 per seed: (clean_tp + reverb_tp) / 200, the same for both sources
    files = [save(tmp_path / "a.pkl", 2, 96, 94), save(tmp_path / "b.pkl", 3, 95, 93),
             save(tmp_path / "c.pkl", 4, 97, 96)]
    f1 = np.array([0.95, 0.94, 0.965])
    assert L.across_seeds(files) == 0  # every mean meets its target
    out = capsys.readouterr().out
    res = stats.ttest_1samp(f1, 0.95)
    line = next(x for x in out.splitlines() if x.strip().startswith("F1 at +-20 ms"))
    assert f"{f1.mean():8.4f} {f1.std(ddof=1):7.4f}" in line and f"{res.statistic:7.2f} {res.pvalue:7.3f}" in line
    assert "  2/3" in line  # seeds 2 and 4 reach 0.95
    half = stats.t.ppf(0.975, 2) * f1.std(ddof=1) / np.sqrt(3)
    assert f"[{f1.mean() - half:.4f}, {f1.mean() + half:.4f}]" in line
    # rebounds (45 + 46) / 100 = 0.91 on every seed: no spread, no test
    reb = next(x for x in out.splitlines() if x.strip().startswith("rebound recall"))
    assert "  0.9100  0.0000" in reb and reb.rstrip().endswith("-")
    assert "0.9500     0.9100" in out and str(tmp_path / "b.pkl") in out
    # a seed that calls a click a stroke: the mean of the detections without strokes misses 0
    assert L.across_seeds(files[:2] + [save(tmp_path / "d.pkl", 5, 97, 96, clicks=1)]) == 1
    capsys.readouterr()
    # runs not made alike (another set of sources left out, an ensemble among single models), a seed
    # given twice, a file not saved by it
    assert L.across_seeds(files[:2] + [save(tmp_path / "e.pkl", 6, 97, 96, sources=("A",))]) == 2
    assert L.across_seeds(files[:2] + [save(tmp_path / "h.pkl", 7, 97, 96, ensemble=3)]) == 2
    assert L.across_seeds(files[:2] + [save(tmp_path / "f.pkl", 2, 97, 96)]) == 2
    (tmp_path / "g.pkl").write_text("not a pickle")
    assert L.across_seeds(files[:2] + [str(tmp_path / "g.pkl")]) == 2
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 4 and all(x.startswith("bench_onsets: --across-seeds") for x in lines)


def test_the_patch_pair_refuses_missing_fold_models_and_bad_thresholds(tmp_path, capsys):
    """``benchmarks/onsets_patch_pair.py`` (rules 20-22): a folder without one fold model a source,
    or a threshold outside (0, 1), is one line and status 2; the pair of two fold models is one
    model of both look-backs at the threshold asked for."""
    pytest.importorskip("onset_scenes")
    require_system("hydrogen")
    import onsets_patch_pair as P

    from zrob_imrl.audio.onset_model import default_model

    empty = str(tmp_path)
    assert P.main(["--long", empty, "--short", empty, "--seed", "0", "--save", str(tmp_path / "p.pkl")]) == 2
    assert P.main(["--long", empty, "--short", empty, "--seed", "0", "--save", str(tmp_path / "p.pkl"),
                   "--threshold", "1.5"]) == 2
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 2 and "not exactly one fold model" in out[0] and "between 0 and 1" in out[1]
    assert not (tmp_path / "p.pkl").exists()
    shipped = default_model()
    both = P.pair(shipped, shipped, 0.36)
    assert both.min_prob == 0.36 and both.look_backs == [24, 24] and P.pair(None, shipped, 0.3).min_prob == 0.3
