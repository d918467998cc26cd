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

from zrob_imrl.audio.onset_model import OnsetModel, default_model
from zrob_imrl.audio.onsets import detect_onsets
from zrob_imrl.calibrate import calibrate_onsets, calibration_plan, save_onset_model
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


def test_strokes_heard_twice_on_most_takes_are_named_in_the_refusal(cfg):
    """A base model that hears a second stroke after every stroke (here: an offset-free model
    whose every candidate is a stroke) leaves no single stroke; the refusal says that the
    detector may be hearing the tail, in one line."""
    shipped = default_model()
    eager = OnsetModel(dict(shipped.weights, f2_bias=np.array([60.0, 0.0], dtype=np.float32)))
    with pytest.raises(ZRobError, match="heard twice") as info:
        calibrate_onsets(StandinRig(cfg, seed=0), cfg, soft=4, loud=0, scenes=1, check_scenes=1, epochs=1, base=eager)
    assert "\n" not in str(info.value) and "bounced" in str(info.value)
