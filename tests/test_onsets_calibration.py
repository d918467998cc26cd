"""``zrob calibrate --onsets``: the onset model fine-tuned on the rig's own drum.

The drum is the stand-in rig's recorded snare (``configs/standin.yaml``: a Colombo snare
hit, which the shipped model's training set leaves out).  The calibration plays single
strokes of the stiff arm; the check is on other takes, of the soft arm, whose rebounds
the simulator knows (the stand-in's hidden contacts, read beside its own rendering).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from zrob_imrl.audio.onset_model import OnsetModel, default_model, model_for
from zrob_imrl.audio.onsets import detect_onsets
from zrob_imrl.calibrate import calibrate_onsets, calibration_base, calibration_plan, save_onset_model
from zrob_imrl.cli import main
from zrob_imrl.config import load_config
from zrob_imrl.errors import ZRobError
from zrob_imrl.reward import match_times
from zrob_imrl.standin import StandinRig

ROOT = Path(__file__).resolve().parent.parent
STANDIN = ROOT / "configs" / "standin.yaml"
#: a small calibration budget: seconds, not minutes
SMALL = dict(soft=12, loud=4, scenes=100, check_scenes=8, epochs=5)
#: held-out takes of the soft arm
TAKES = 50

pytestmark = pytest.mark.needs("hydrogen")


class HeardRig(StandinRig):
    """The stand-in, keeping the contacts of its last take (its takes carry none, as hardware's)."""

    def _simulate(self, plan, drum):
        out = super()._simulate(plan, drum)
        self.last = out
        return out

    def contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """The last take's contacts: times (s from its first sample) and amplitudes at the microphone."""
        _, _, _, result, start, _ = self.last
        times = np.array([h.time + self._hidden.latency - start for h in result.hits])
        amps = np.array([self._hidden.gains[h.arm] for h in result.hits]) * self._acoustics.amplitude(
            [h.velocity for h in result.hits])
        return times, amps


def strokes(times: np.ndarray, amps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The strokes a detector should hear: contacts of at least 20 % of the take's loudest, each
    at least 25 ms (``onsets.min_gap``) after the previous such one; and which are rebounds."""
    kept: list[float] = []
    for t, a in zip(times, amps):
        if a >= 0.2 * amps.max() and (not kept or t - kept[-1] >= 0.025):
            kept.append(float(t))
    return np.array(kept), np.arange(len(kept)) > 0


@pytest.fixture(scope="module")
def cfg():
    cfg = load_config(STANDIN, ["standin.seed=2"])
    if not Path(cfg.standin.sound).is_file():
        pytest.skip(f"{cfg.standin.sound} is not installed")
    return cfg


@pytest.fixture(scope="module")
def calibrated(cfg):
    import torch

    torch.set_num_threads(1)
    return calibrate_onsets(HeardRig(cfg, seed=0), cfg, **SMALL)


def test_the_drum_is_not_one_the_shipped_model_was_trained_on(cfg):
    assert Path(cfg.standin.sound).name not in set(default_model().weights["training_hits"])


def test_a_calibrated_detector_finds_more_rebounds_of_held_out_takes(cfg, calibrated):
    rig = HeardRig(cfg, seed=123)            # other takes than the calibration's, of the other arm
    rng = np.random.default_rng(5)
    arm = cfg.arm("left")
    # per detector: onsets, matched, rebounds, rebounds found, detections
    tally = {"shipped": np.zeros(5, int), "calibrated": np.zeros(5, int)}
    for _ in range(TAKES):
        take = rig.perform(calibration_plan(cfg, "left", rng.uniform(5.0, 8.0), rng.uniform(*arm.A_range)))
        truth, rebound = strokes(*rig.contacts())
        for name, model in (("shipped", default_model()), ("calibrated", calibrated.model)):
            est = detect_onsets(take.audio, take.sr, cfg, model=model).times
            m = match_times(truth, est, 0.02)
            found = np.zeros(len(truth), dtype=bool)
            found[[i for i, _ in m.pairs]] = True
            tally[name] += [len(truth), found.sum(), rebound.sum(), found[rebound].sum(), len(est)]
    shipped, cal = tally["shipped"], tally["calibrated"]
    assert shipped[2] >= 30                                   # the takes do rebound
    assert cal[3] > shipped[3]                                # more of the rebounds found
    extra = {k: v[4] - v[1] for k, v in tally.items()}
    assert extra["calibrated"] <= extra["shipped"] + 3        # at the price of a few extra onsets at most
    f1 = {k: 2 * v[1] / (v[0] + v[4]) for k, v in tally.items()}
    assert f1["calibrated"] > f1["shipped"]
    # and on the scenes of its own strokes held out of the fine-tuning
    assert calibrated.after.rebounds_found > calibrated.before.rebounds_found
    assert calibrated.heard >= 12 and calibrated.bounced <= 2


def test_the_model_file_is_what_the_config_loads(cfg, calibrated, tmp_path):
    rig_yaml = tmp_path / "rig.yaml"
    rig_yaml.write_text("# my rig\nrig: standin   # the stand-in\nonsets:\n  min_prob: 0.5  # as shipped\n")
    value = save_onset_model(calibrated.model, tmp_path / "rig.onsets.npz", rig_yaml)
    assert value == "rig.onsets.npz"                          # beside the config: its name alone
    text = rig_yaml.read_text()
    assert text.startswith("# my rig\nrig: standin   # the stand-in\nonsets:\n  min_prob: 0.5  # as shipped\n")
    loaded = load_config(rig_yaml, ["standin.seed=2"])
    assert loaded.onsets.model == str(tmp_path / "rig.onsets.npz")
    take = HeardRig(cfg, seed=7).perform(calibration_plan(cfg, "left", 5.0, cfg.arm("left").A_range[1]))
    by_config = detect_onsets(take.audio, take.sr, loaded)
    by_model = detect_onsets(take.audio, take.sr, cfg, model=calibrated.model)
    np.testing.assert_array_equal(by_config.times, by_model.times)
    saved = OnsetModel.load(tmp_path / "rig.onsets.npz")
    for k, v in calibrated.model.w.items():
        np.testing.assert_array_equal(saved.w[k], v)
    # without onsets.model, the shipped model, as before
    assert load_config(None).onsets.model == ""


def test_cli_calibrates_stores_beside_the_config_and_train_and_rescore_use_it(tmp_path, capsys):
    rig_yaml = tmp_path / "rig.yaml"
    rig_yaml.write_text(STANDIN.read_text() + "train:\n  record: true\n")
    args = ["calibrate", "--onsets", "--config", str(rig_yaml), "--strokes", "6", "--loud", "2",
            "--scenes", "12", "--epochs", "1"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "playing 8 single strokes" in out and "before" in out and "after" in out
    model = tmp_path / "rig.onsets.npz"
    assert model.is_file() and yaml.safe_load(rig_yaml.read_text())["onsets"]["model"] == "rig.onsets.npz"
    midi = ROOT / "midi" / "triplets.mid"
    runs = tmp_path / "runs"
    assert main(["train", "--config", str(rig_yaml), "--midi", str(midi), "--episodes", "1", "--steps", "2",
                 "--runs-dir", str(runs)]) == 0
    run = next(runs.iterdir())
    assert yaml.safe_load((run / "config.yaml").read_text())["onsets"]["model"] == str(model)
    capsys.readouterr()
    assert main(["rescore", str(run), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["takes"] == 2 and doc["changed_takes"] == 0     # the detector the run trained with


def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys):
    assert main(["calibrate", "--onsets"]) == 2
    assert capsys.readouterr().err.strip().count("\n") == 0
    (tmp_path / "dir.npz").mkdir()
    rig_yaml = tmp_path / "rig.yaml"
    rig_yaml.write_text("rig: standin\n")
    assert main(["calibrate", "--onsets", "--config", str(rig_yaml), "--out", str(tmp_path / "dir.npz")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("zrob calibrate: error:") and err.count("\n") == 1
    assert main(["calibrate", "--onsets", "--identify", "--config", str(rig_yaml)]) == 2
    capsys.readouterr()
    wav = tmp_path / "take.wav"
    import soundfile as sf

    sf.write(wav, np.zeros(4410, np.float32), 44100)
    assert main(["onsets", str(wav), "--set", f"onsets.model={tmp_path / 'none.npz'}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("zrob onsets: error: onsets.model") and err.count("\n") == 1
    assert rig_yaml.read_text() == "rig: standin\n" and sorted(p.name for p in tmp_path.iterdir()) == [
        "dir.npz", "rig.yaml", "take.wav"]


def test_a_config_that_cannot_take_the_key_leaves_no_model_file(calibrated, tmp_path):
    from zrob_imrl.errors import ConfigError

    rig_yaml = tmp_path / "rig.yaml"
    rig_yaml.write_text("onsets: {method: learned}\n")
    with pytest.raises(ConfigError, match="by hand"):
        save_onset_model(calibrated.model, tmp_path / "rig.onsets.npz", rig_yaml)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig.yaml"]
    assert rig_yaml.read_text() == "onsets: {method: learned}\n"


def test_the_base_model_is_what_hears_the_strokes(cfg):
    """``base=``: the strokes are heard by the given model, not the shipped one (the
    leave-one-source-out benchmark calibrates fold models that have not heard the drum).  A
    base whose output layer says "no stroke" to everything hears none, and is refused."""
    shipped = default_model()
    deaf = OnsetModel(dict(shipped.weights, f2_bias=np.array([-60.0, 0.0], dtype=np.float32)))
    with pytest.raises(ZRobError, match="heard 0 single strokes"):
        calibrate_onsets(StandinRig(cfg, seed=0), cfg, soft=4, loud=0, scenes=1, check_scenes=1, epochs=1, base=deaf)


def test_a_config_that_names_an_older_shipped_model_is_calibrated_from_it(cfg, tmp_path):
    """``onsets.model: shipped:1`` (the model a rig's runs were made with) is the model the
    calibration starts from and hears the strokes with; ``""`` and a file calibrated before
    start from the newest shipped model."""
    import dataclasses

    import torch

    torch.set_num_threads(1)
    older = dataclasses.replace(cfg, onsets=dataclasses.replace(cfg.onsets, model="shipped:1"))
    assert calibration_base(older) is model_for("shipped:1")
    assert calibration_base(cfg) is default_model()
    (tmp_path / "drum.npz").write_bytes(b"")
    on_file = dataclasses.replace(cfg, onsets=dataclasses.replace(cfg.onsets, model=str(tmp_path / "drum.npz")))
    assert calibration_base(on_file) is default_model()

    tiny = dict(soft=6, loud=0, scenes=4, check_scenes=2, epochs=1)
    named = calibrate_onsets(StandinRig(older, seed=0), older, **tiny)
    given = calibrate_onsets(StandinRig(cfg, seed=0), cfg, base=model_for("shipped:1"), **tiny)
    newest = calibrate_onsets(StandinRig(cfg, seed=0), cfg, **tiny)
    assert named.before == given.before and named.after == given.after
    assert all(np.array_equal(named.model.weights[k], given.model.weights[k]) for k in given.model.weights)
    assert not all(np.array_equal(named.model.weights[k], newest.model.weights[k]) for k in newest.model.weights)


def test_a_detector_that_hears_every_tail_as_a_stroke_is_calibrated_and_told_so(cfg):
    """A base model whose every candidate is a stroke hears a second onset in every stroke's
    tail, the same in all of them: no bounce, so the strokes are kept (before the bounce
    check compared strokes, this refused) and the progress says it heard the drum's tail."""
    shipped = default_model()
    eager = OnsetModel(dict(shipped.weights, f2_bias=np.array([60.0, 0.0], dtype=np.float32)))
    said: list[str] = []
    cal = calibrate_onsets(StandinRig(cfg, seed=0), cfg, soft=6, loud=0, scenes=2, check_scenes=1, epochs=1,
                           base=eager, progress=said.append)
    assert cal.heard == 6 and cal.bounced == 0
    assert any("the drum's own tail" in line for line in said)


def test_calibration_scenes_by_level_place_each_recording_near_its_own_loudness():
    """``drum_scene(by_level=True)``: three soft recordings (a 300 Hz knock, peaks 0.05-0.1) and
    three loud ones (a 5 kHz crack, peaks 0.8-1): every placed stroke of the scenes is a soft
    recording when it is placed soft and a loud one when placed loud. Without it, recordings
    are placed at any level, so some loud strokes are knocks."""
    from zrob_imrl.audio.onset_tuning import drum_scene

    sr, pre = 44100, 88
    t = np.arange(int(0.03 * sr)) / sr

    def hit(freq, peak):
        h = np.zeros(pre + len(t), np.float32)
        h[pre:] = peak * np.sin(2 * np.pi * freq * t) * np.exp(-t / 0.003)
        return h

    hits = [hit(300.0, p) for p in (0.05, 0.07, 0.1)] + [hit(5000.0, p) for p in (0.8, 0.9, 1.0)]
    noise = [np.zeros(sr, np.float32)]

    def strokes(by_level):
        out = []  # (placed peak, high-frequency share) per stroke
        for seed in range(30):
            y, times, _ = drum_scene(hits, pre, noise, np.random.default_rng(seed), sr, by_level=by_level)
            for tt in times:
                seg = y[int(round(tt * sr)): int(round(tt * sr)) + int(0.01 * sr)].astype(np.float64)
                spec = np.abs(np.fft.rfft(seg)) ** 2
                f = np.fft.rfftfreq(len(seg), 1.0 / sr)
                out.append((np.abs(seg).max(), spec[f > 2000].sum() / spec.sum()))
        return np.array(out)

    on = strokes(True)
    assert len(on) > 100
    assert np.all(on[on[:, 0] > 0.5, 1] > 0.9) and np.all(on[on[:, 0] < 0.1, 1] < 0.1)
    off = strokes(False)
    assert np.any(off[off[:, 0] > 0.5, 1] < 0.1)  # a knock placed loud


def test_calibration_scenes_carry_clicks_that_are_no_strokes():
    """``drum_scene(clicks=...)``: servo clicks beside stroke groups and scenes of clicks alone,
    none of them labelled; ``clicks=0`` draws the scene exactly as without the argument.

    The "drum" is a unit impulse, so each stroke is one burst over the floor and so is each
    click (a 4 ms ring): without clicks the bursts are the strokes, one for one."""
    from zrob_imrl.audio.onset_tuning import drum_scene

    sr, pre = 44100, 88
    hit = np.zeros(4000, np.float32)
    hit[pre] = 1.0
    noise = [(1e-4 * np.random.default_rng(7).standard_normal(sr)).astype(np.float32)]

    def bursts(y: np.ndarray) -> int:
        loud = np.flatnonzero(np.abs(y) > 3e-3)
        return int(len(loud) and 1 + np.count_nonzero(np.diff(loud) > int(0.001 * sr)))

    plain = drum_scene([hit], pre, noise, np.random.default_rng(1), sr)
    same = drum_scene([hit], pre, noise, np.random.default_rng(1), sr, clicks=0.0)
    for a, b in zip(plain, same):
        np.testing.assert_array_equal(a, b)
    alone = groups = clicks = 0
    for seed in range(40):
        y, times, rebound = drum_scene([hit], pre, noise, np.random.default_rng(seed), sr)
        assert bursts(y) == len(times)                        # no clicks: a burst per stroke
        y, times, rebound = drum_scene([hit], pre, noise, np.random.default_rng(seed), sr, clicks=1.0)
        if len(times) == 0:
            alone += 1
            assert bursts(y) >= 5                             # clicks alone, none labelled
        else:
            groups += int(np.count_nonzero(~rebound))
            clicks += bursts(y) - len(times)
    assert 10 <= alone <= 30
    assert clicks >= 0.7 * groups                             # a click beside (nearly) every group


def test_calibration_scenes_swell_the_strokes_tails_not_their_attacks():
    """``drum_scene(swells=...)``: a placed stroke's tail swells and ebbs in one band (training
    recipe 5's ``band_swells``), its first 6 ms after the onset stay the recorded stroke's;
    ``swells=0`` draws the scene exactly as without the argument."""
    from zrob_imrl.audio.onset_tuning import drum_scene

    sr, pre = 44100, 88
    t = np.arange(int(0.6 * sr)) / sr
    hit = (np.random.default_rng(3).standard_normal(len(t)) * np.exp(-t / 0.08)).astype(np.float32)
    hit[:pre] = 0.0
    hit *= 0.1 / np.abs(hit).max()   # placed at up to twice its peak: far from clipping
    noise = [(1e-6 * np.random.default_rng(7).standard_normal(sr)).astype(np.float32)]
    plain = drum_scene([hit], pre, noise, np.random.default_rng(1), sr)
    for a, b in zip(plain, drum_scene([hit], pre, noise, np.random.default_rng(1), sr, swells=0.0)):
        np.testing.assert_array_equal(a, b)
    swings = []
    for seed in range(6):
        for swells in (0.0, 1.0):
            y, times, _ = drum_scene([hit], pre, noise, np.random.default_rng(seed), sr, swells=swells)
            i0 = int(round(times[0] * sr))   # the scene's first stroke, 150-200 ms in, alone so far
            attack = hit[pre:pre + int(0.006 * sr)]
            level = float(np.dot(y[i0:i0 + len(attack)], attack) / np.dot(attack, attack))
            # the attack: the stroke, scaled (the floor is 1e-6)
            np.testing.assert_allclose(y[i0:i0 + len(attack)], level * attack, atol=1e-4 * abs(level))
            end = min(i0 + int(0.05 * sr), int(round(times[1] * sr)) - pre if len(times) > 1 else len(y))
            recorded = level * hit[pre + int(0.02 * sr):pre + end - i0]
            moved = y[i0 + int(0.02 * sr):end] - recorded        # 20-50 ms after the onset
            swings.append((swells, float(np.sqrt(np.mean(moved ** 2) / np.mean(recorded ** 2)))))
    assert all(s < 1e-3 for w, s in swings if w == 0.0)                  # no swells: the tail as recorded
    assert sum(s > 0.03 for w, s in swings if w == 1.0) >= 4               # swells: the tail moved (one band)


def _drum_strokes(n: int, sr: int, seed: int = 3) -> list[np.ndarray]:
    """``n`` recordings of one stroke of a drum whose tail swells at 36 ms (as BJA Pacific's
    snare does for a detector that never heard it), each over its own faint floor."""
    from zrob_imrl.calibrate import HIT_LEN, HIT_PRE

    pre, t = int(round(HIT_PRE * sr)), np.arange(int(round(HIT_LEN * sr))) / sr
    tail = np.exp(-t / 0.02) * (1.0 + 1.5 * np.exp(-((t - 0.036) / 0.006) ** 2))  # -8 dB at 36 ms
    hit = np.random.default_rng(seed).standard_normal(len(t)) * tail
    out = []
    for k in range(n):
        floor = 1e-4 * np.random.default_rng(100 + k).standard_normal(pre + len(t))
        out.append((floor + np.concatenate([np.zeros(pre), hit])).astype(np.float32))
    return out


def test_a_later_onset_that_every_stroke_shares_is_the_drum_a_new_attack_is_a_bounce():
    """``bounced_strokes``: the detector hears a second onset 36 ms after each of six strokes;
    where the stroke sounds as its kind's other strokes do there (the drum's own swelling
    tail) it did not bounce, where a second copy of the stroke starts (half as loud) it did.
    A kind with fewer than 3 strokes has nothing to compare with: a later onset is a bounce."""
    from zrob_imrl.calibrate import HIT_PRE, bounced_strokes

    sr = 44100
    segs = _drum_strokes(6, sr)
    later = [np.array([0.036])] * 6
    assert bounced_strokes(segs, later, ["soft"] * 6, sr) == [False] * 6
    at = int(round((HIT_PRE + 0.036) * sr)) - int(round(HIT_PRE * sr))
    for k in (1, 4):
        segs[k][at:] += 0.5 * segs[k][:len(segs[k]) - at]
    assert bounced_strokes(segs, later, ["soft"] * 6, sr) == [False, True, False, False, True, False]
    # no later onset heard: no bounce, whatever the sound; a kind of two: every later onset is one
    assert bounced_strokes(segs, [np.zeros(0)] * 6, ["soft"] * 6, sr) == [False] * 6
    assert bounced_strokes(segs[:2], later[:2], ["loud"] * 2, sr) == [True, True]


def test_the_soft_arms_real_bounce_is_left_out_and_its_single_strokes_kept(cfg):
    """On the stand-in, the soft arm's 8 soft strokes: the simulator's contacts say one
    bounced (a second contact 52 ms after the first at half its speed); the recording keeps
    the other seven."""
    from zrob_imrl.calibrate import HIT_LEN, onset_calibration_plans, record_strokes, stroke_kinds

    rig = StandinRig(cfg, seed=0)
    contacts = []
    simulate = rig._simulate

    def counting(plan, drum):  # the simulator's own contacts, which the takes do not carry
        out = simulate(plan, drum)
        contacts.append([h.time for h in out[3].hits if h.arm == "left"])
        return out

    rig._simulate = counting
    plans = onset_calibration_plans(cfg, "left", soft=8, loud=0)
    assert stroke_kinds(cfg, plans) == ["soft"] * 8
    assert stroke_kinds(cfg, onset_calibration_plans(cfg, "right")) == ["soft"] * 16 + ["loud"] * 4
    said: list[str] = []
    hits, noise, missed, bad, bounced = record_strokes(rig, cfg, plans, progress=said.append)
    truly = sum(any(0.025 < c - h[0] < HIT_LEN for c in h[1:]) for h in contacts)
    assert truly == 1 and missed == 0 and bad == 0
    assert bounced == truly and len(hits) == 8 - truly and noise
    assert not any("tail" in line for line in said)   # the shipped model hears no tail as a stroke here


def test_strokes_heard_twice_on_most_takes_are_named_in_the_refusal(cfg):
    """A rig where the other arm strikes softly 50-100 ms after 8 of 10 calibration strokes
    (at four delays, two strokes at each) leaves too few single
    strokes; the refusal says so, and that the detector may be hearing the tail, in one line."""
    from zrob_imrl.trajectory import Stroke, make_plan

    class Doubling(StandinRig):
        def perform(self, plan):
            s = plan.strokes[0]
            if self.takes % 5:
                other = cfg.arm("left")
                late = Stroke("left", s.time + 0.05 + 0.012 * (self.takes % 5), other.f_range[0],
                              other.A_range[0], other.B)
                plan = make_plan(plan.duration, plan.arms, [s, late], plan.hold)
            return super().perform(plan)

    with pytest.raises(ZRobError, match="heard twice") as info:
        calibrate_onsets(Doubling(cfg, seed=0), cfg, soft=10, loud=0, scenes=1, check_scenes=1, epochs=1)
    assert "\n" not in str(info.value) and "bounced" in str(info.value)
