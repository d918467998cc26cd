"""How a run turned out (``zrob_imrl.outcome``): the double-stroke counts and ``evaluate``."""

from pathlib import Path

import numpy as np
import pytest

from zrob_imrl.outcome import (EVAL_VERSION, detected_rebounds, double_stroke_run, episodic, evaluate,
                               hit_rebounds, multi_strokes, take_outcome)
from zrob_imrl.sim.arm import Hit
from zrob_imrl.train import RunError, train

ROOT = Path(__file__).resolve().parent.parent
NOTES = np.array([0.0, 0.125, 0.25])


def test_a_next_note_played_early_is_not_a_double_stroke():
    # every note matched, the second and third strokes 13 and 15 ms early: nothing extra
    onsets = np.array([0.0, 0.112, 0.235])
    assert multi_strokes(onsets, [(0, 0), (1, 1), (2, 2)], NOTES).tolist() == [0, 0, 0]


def test_extra_onsets_after_a_note_are_double_strokes():
    # a rebound 40 ms after the first note, one 60 ms after the last, and an extra onset
    # 8 ms before the second note (not a rebound: it is that note's flam)
    onsets = np.array([0.0, 0.040, 0.117, 0.125, 0.25, 0.31])
    assert multi_strokes(onsets, [(0, 0), (1, 3), (2, 4)], NOTES).tolist() == [1, 0, 1]
    # a rebound 130 ms after a note is too late to count
    assert multi_strokes(np.array([0.0, 0.13]), [(0, 0)], NOTES[:1]).tolist() == [0]
    # two rebounds after one note: a triple stroke
    assert multi_strokes(np.array([0.0, 0.04, 0.08, 0.125]), [(0, 0), (1, 3)], NOTES[:2]).tolist() == [2, 0]


def test_a_stroke_played_early_is_its_note_not_a_rebound_of_the_one_before():
    # notes 125 ms apart, the third played 28 ms early, no rebounds at all
    notes = np.array([0.0, 0.125, 0.25, 0.375])
    onsets = np.array([0.0, 0.125, 0.222, 0.375])
    assert detected_rebounds(onsets, notes, window=0.050).tolist() == [0, 0, 0, 0]
    # the old +-20 ms matching: the early stroke was "missed + extra", and the extra a
    # rebound of the second note, 97 ms after it and 28 ms before the third
    assert detected_rebounds(onsets, notes, window=0.020).tolist() == [0, 1, 0, 0]
    take = take_outcome(onsets, notes, window=0.050)
    assert (take["recall"], take["precision"], take["extra"], take["multi"]) == (1.0, 1.0, 0.0, 0.0)


def test_rebounds_from_the_simulators_hits_count_per_arm():
    notes, arms = np.array([0.0, 0.125, 0.25, 0.375]), ["R", "L", "R", "L"]
    hits = [Hit(0.0, "R", 1.0), Hit(0.05, "R", 0.3), Hit(0.09, "R", 0.25),  # note 0: a triple stroke
            Hit(0.06, "L", 0.2),                                           # before L's note: no rebound
            Hit(0.13, "L", 1.0), Hit(0.25, "R", 1.0), Hit(0.35, "R", 0.3),  # note 2: a double stroke
            Hit(0.345, "L", 1.0)]                                          # note 3 played 30 ms early
    assert hit_rebounds(hits, notes, arms, window=0.050).tolist() == [2, 0, 1, 0]
    # a hit of the arm's next note played early is that note's, not a rebound
    assert hit_rebounds([Hit(0.0, "R", 1), Hit(0.21, "R", 1)], np.array([0.0, 0.25]), ["R", "R"], 0.05).tolist() == [0, 0]
    # the stick's chatter on the head (a bounce at a tenth of the stroke's speed) is not a rebound
    chatter = [Hit(0.0, "R", 20.0), Hit(0.012, "R", 6.0), Hit(0.026, "R", 2.0), Hit(0.045, "R", 8.0)]
    assert hit_rebounds(chatter, np.array([0.0]), ["R"], 0.05).tolist() == [1]   # only the 8 m/s one
    # without the speed rule the 2 m/s bounce is still chatter: 14 ms after a faster hit
    assert hit_rebounds(chatter, np.array([0.0]), ["R"], 0.05, min_velocity=0.0).tolist() == [1]
    take = take_outcome([0.0, 0.125, 0.25, 0.375], notes, 0.050, hits, arms)
    assert (take["multi"], take["multi_hits"], take["triple_hits"]) == (0.0, 0.5, 0.25)
    assert take_outcome([0.0], notes, 0.050)["multi_hits"] is None  # no hits: not the simulated rig


def test_a_bouncing_sticks_chatter_is_one_hit_however_fast_its_bounces():
    # protocol change 5, a take of the tuning grid (straight eighths, literal, seed 0): the
    # right arm's stick bounces 15 and 25 ms after each 17 m/s stroke at 8 and 3.8 m/s;
    # the third bounce is 25 ms after the stroke and 22 % of its speed, but only 10 ms
    # after the bounce before: chatter, not a double stroke (version 3 counted it)
    hits = [Hit(0.0057, "right", 16.95), Hit(0.0205, "right", 7.99), Hit(0.0309, "right", 3.80),
            Hit(0.2563, "right", 17.34), Hit(0.2714, "right", 8.19), Hit(0.2819, "right", 3.86)]
    assert hit_rebounds(hits, np.array([0.0, 0.25]), ["right", "right"], 0.05).tolist() == [0, 0]
    # a stick that flies 25 ms or more between two hits played two strokes
    hits = [Hit(0.0, "right", 17.0), Hit(0.014, "right", 8.0), Hit(0.040, "right", 5.0)]
    assert hit_rebounds(hits, np.array([0.0]), ["right"], 0.05).tolist() == [1]


def test_a_stroke_played_early_whose_rebound_lands_on_the_beat_is_that_notes_double_stroke():
    # protocol change 5, a take of the tuning grid (straight eighths, norm-0.1, seed 1): the
    # left arm strikes 29 ms before its note at 19 m/s and rebounds at 11 m/s 7 ms after
    # it; the rebound is nearest the note, so the one-to-one match takes it as the stroke
    notes, arms = np.array([0.0, 0.125, 0.25]), ["right", "left", "right"]
    hits = [Hit(0.0079, "right", 16.8), Hit(0.0964, "left", 19.1), Hit(0.132, "left", 11.4),
            Hit(0.1666, "left", 2.0), Hit(0.2575, "right", 16.9)]
    # the stroke is the faster hit; its rebound 36 ms later counts, the 2 m/s hit after it not
    assert hit_rebounds(hits, notes, arms, 0.05).tolist() == [0, 1, 0]
    onsets = np.array([0.0077, 0.0962, 0.1318, 0.2573])
    strengths = np.array([0.144, 0.136, 0.100, 0.149])
    # detected: the louder onset 36 ms before the matched one is the left note's stroke ...
    assert detected_rebounds(onsets, notes, 0.05, strengths).tolist() == [0, 1, 0]
    # ... where version 3 (no strengths) called it a rebound of the right arm's note before
    assert detected_rebounds(onsets, notes, 0.05).tolist() == [1, 0, 0]
    # a softer onset before the matched one stays what it was (here the right note's rebound)
    soft = np.array([0.144, 0.090, 0.100, 0.149])
    assert detected_rebounds(onsets, notes, 0.05, soft).tolist() == [1, 0, 0]
    take = take_outcome(onsets, notes, 0.05, hits, arms, strengths)
    assert (take["recall"], take["extra"], take["multi"], take["multi_hits"]) == (1.0, 1.0, 1 / 3, 1 / 3)


def test_a_double_stroke_run_needs_the_share_and_the_recall():
    assert double_stroke_run(0.2, 0.9) and not double_stroke_run(0.19, 1.0) and not double_stroke_run(0.5, 0.89)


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
    assert r["version"] == EVAL_VERSION and r["window"] == run.cfg.reward.window
    assert 0 <= r["multi_hits"] <= 1 and 0 <= r["triple_hits"] <= r["multi_hits"]  # the simulated rig's hits
    assert 0 <= r["triple"] <= r["multi"] <= 1 and r["double_run"] == double_stroke_run(r["multi"], r["recall"])
    assert evaluate(run, takes=2) == r  # the simulated rig replays the same takes


def test_evaluate_refuses_an_unfinished_run_and_run_dir_a_used_directory(tmp_path, cfg):
    from zrob_imrl.train import start_run

    run = start_run(ROOT / "midi" / "triplets.mid", cfg, intrinsic=False, run_dir=tmp_path / "run")
    with pytest.raises(RunError, match="no final policy"):
        evaluate(run, takes=1)
    with pytest.raises(RunError, match="already exists"):
        train(midi=ROOT / "midi" / "triplets.mid", episodes=1, steps=1, quiet=True, run_dir=tmp_path / "run")
