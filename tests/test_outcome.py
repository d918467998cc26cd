"""How a run turned out (``zrob_imrl.outcome``): the double-stroke metric and ``evaluate``."""

from pathlib import Path

import numpy as np
import pytest

from zrob_imrl.outcome import episodic, evaluate, multi_strokes
from zrob_imrl.train import RunError, train

ROOT = Path(__file__).resolve().parent.parent
NOTES = np.array([0.0, 0.125, 0.25])


def test_a_next_note_played_early_is_not_a_double_stroke():
    # every note matched, the second and third strokes 13 and 15 ms early: nothing extra
    onsets = np.array([0.0, 0.112, 0.235])
    assert multi_strokes(onsets, [(0, 0), (1, 1), (2, 2)], NOTES) == 0


def test_extra_onsets_after_a_note_are_double_strokes():
    # a rebound 40 ms after the first note, one 60 ms after the last, and an extra onset
    # 8 ms before the second note (not a rebound: it is that note's flam)
    onsets = np.array([0.0, 0.040, 0.117, 0.125, 0.25, 0.31])
    assert multi_strokes(onsets, [(0, 0), (1, 3), (2, 4)], NOTES) == 2
    # a rebound 130 ms after a note is too late to count
    assert multi_strokes(np.array([0.0, 0.13]), [(0, 0)], NOTES[:1]) == 0


def test_evaluate_a_finished_run(tmp_path):
    run = train(midi=ROOT / "midi" / "triplets.mid", episodes=2, steps=2, seed=3, quiet=True,
                run_dir=tmp_path / "run")
    assert run.path == tmp_path / "run"
    r = evaluate(run, takes=2)
    m = run.metrics()
    assert episodic(run, "r").tolist() == pytest.approx([m[0]["r"] + m[1]["r"], m[2]["r"] + m[3]["r"]])
    assert r["r_first"] == r["r_last"] == pytest.approx(episodic(run).mean())  # fewer than 10 episodes
    assert r["takes"] == 2 and r["seed"] == 3 and r["midi"] == "triplets.mid"
    assert 0 <= r["precision"] <= 1 and 0 <= r["recall"] <= 1 and 0 <= r["f1"] <= 1 and r["extra"] >= 0
    assert set(r["params"]) == set(run.cfg.arm_names)
    assert evaluate(run, takes=2) == r  # the simulated rig replays the same takes


def test_evaluate_refuses_an_unfinished_run_and_run_dir_a_used_directory(tmp_path, cfg):
    from zrob_imrl.train import start_run

    run = start_run(ROOT / "midi" / "triplets.mid", cfg, intrinsic=False, run_dir=tmp_path / "run")
    with pytest.raises(RunError, match="no final policy"):
        evaluate(run, takes=1)
    with pytest.raises(RunError, match="already exists"):
        train(midi=ROOT / "midi" / "triplets.mid", episodes=1, steps=1, quiet=True, run_dir=tmp_path / "run")
