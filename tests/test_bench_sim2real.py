"""benchmarks/bench_sim2real.py's counting: takes to reach and hold the threshold, the
identification's takes added, the ratio's bootstrap interval; a tiny bench resumed elsewhere."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_sim2real as bench  # noqa: E402


def test_takes_count_to_the_first_episode_that_holds_the_threshold():
    c = [-1.0, -0.2, -1.0, -0.2, -0.2, -0.1, -0.1]
    # a lucky episode 2 alone does not count: from episode 4 on, three episodes average >= -0.22
    assert bench.takes_to(c, -0.22, steps=25, hold=3) == (4 * 25, True)
    assert bench.takes_to(c, -0.05, steps=25, hold=3) == (7 * 25, False)   # never: all its takes
    assert bench.converged([0.0] * 8 + [-0.1, -0.3]) == -0.2                # the last 20 %


def test_pretrained_takes_include_the_identification_and_use_the_scratch_threshold():
    scratch = {"curve": [-0.5] * 5 + [-0.1] * 5, "steps": 10}
    pre = {"curve": [-0.105] * 10, "steps": 10, "id_takes": 60}
    results = {("scratch", "p", 1): scratch, ("pretrained", "p", 1): pre}
    (row,) = bench.analyse(results, ["p"], [1], hold=3)
    assert row["C"] == -0.1 and abs(row["threshold"] + 0.11) < 1e-12
    assert row["scratch"] == 6 * 10 and row["pretrained"] == 60 + 10  # scratch holds from episode 6
    assert bench.analyse(results, ["p"], [1, 2], hold=3) == [row]         # seed 2 not done yet: left out


def test_the_bootstrap_interval_holds_the_ratio_of_the_medians():
    a, b = np.array([400.0, 500, 600, 800]), np.array([100.0, 90, 110, 120])
    lo, hi = bench.bootstrap_ratio(a, b)
    assert lo <= np.median(a) / np.median(b) <= hi and lo > 3 and hi < 9


def test_a_bench_moved_elsewhere_goes_on_where_it_stopped(tmp_path):
    """Every job's result is kept, and the directory may move (a bench kept in git under
    results/ goes on in another clone): the same arguments there run nothing again."""
    import shutil
    import subprocess

    small = ["--seeds", "1", "--patterns", "straight_eighths", "--episodes", "2", "--steps", "2",
             "--pretrain-episodes", "2", "--id-takes", "6", "--id-restarts", "1", "--id-evals", "20",
             "--processes", "1"]
    bench = [sys.executable, str(ROOT / "benchmarks" / "bench_sim2real.py")]
    first = subprocess.run([*bench, "--out", str(tmp_path / "a"), *small], capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    assert "0 done before, 3 to run" in first.stdout
    shutil.move(tmp_path / "a", tmp_path / "b")
    again = subprocess.run([*bench, "--out", str(tmp_path / "b"), *small], capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert "3 done before, 0 to run" in again.stdout
    other = subprocess.run([*bench, "--out", str(tmp_path / "b"), *small[:-2], "--processes", "1", "--steps", "3"],
                           capture_output=True, text=True)
    assert other.returncode == 2 and "holds a bench with other settings" in other.stderr
