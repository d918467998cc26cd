"""zrob play on a short trained run (zrob plot: test_plot_training.py)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from zrob_imrl import load_midi
from zrob_imrl.play import play
from zrob_imrl.train import train

ROOT = Path(__file__).resolve().parent.parent
MIDI = ROOT / "midi" / "waltz_3_4.mid"
ZROB = [shutil.which("zrob")] if shutil.which("zrob") else [sys.executable, "-m", "zrob_imrl"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    a = train(midi=MIDI, intrinsic=True, episodes=2, steps=3, seed=1, quiet=True, overrides=[f"train.runs_dir={d}"])
    b = train(midi=MIDI, intrinsic=True, episodes=2, steps=3, seed=2, quiet=True, overrides=[f"train.runs_dir={d}"])
    c = train(midi=MIDI, episodes=2, steps=3, seed=1, quiet=True, overrides=[f"train.runs_dir={d}"])
    return a, b, c


def zrob(*args):
    return subprocess.run([*ZROB, *args], capture_output=True, text=True, timeout=300)


def test_play_follows_the_policy_and_reports(runs):
    run = runs[0]
    pattern, takes = play(run, repeat=2)
    assert len(takes) == 2
    from zrob_imrl.agent import DDPG

    agent = DDPG.load(run.path / "policy.pt")
    np.testing.assert_allclose(takes[0].action, agent.act(np.zeros(agent.obs_dim, np.float32), explore=False), rtol=1e-6)
    for t in takes:
        assert len(t.errors) == len(pattern.notes) and t.missed + np.sum(~np.isnan(t.errors)) == len(pattern.notes)
        assert t.r_ext == t.r_matched <= 0 and t.r_paper <= 0
        assert len(t.predicted) > 0  # the internal model's onsets
    _, fixed = play(run, action="best")
    np.testing.assert_allclose(fixed[0].action, run.best["action"])


def test_play_cli_json_audio_midi_plot(runs, tmp_path):
    out = zrob("play", "--run", str(runs[0].path), "--repeat", "2", "--json", "--save-audio", str(tmp_path / "a"),
               "--export-midi", str(tmp_path / "p.mid"), "--plot", str(tmp_path / "p.png"))
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert len(doc["takes"]) == 2
    t = doc["takes"][0]
    for key in ("onsets", "notes", "timing_error_ms", "extra", "missed", "r_ext"):
        assert key in t
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["take_01.wav", "take_02.wav"]
    exported = load_midi(tmp_path / "p.mid")
    assert 0 < len(exported.notes) <= len(t["onsets"])
    onset_times = [max(o["time"], 0.0) for o in t["onsets"] if -0.1 <= o["time"] < 1.0]
    assert [n.time for n in exported.notes] == pytest.approx(onset_times, abs=2e-3)
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


def test_play_errors(runs, tmp_path):
    for args, words in ((["--run", str(tmp_path / "x")], "not found"),
                        (["--run", str(runs[0].path), "--action", "0,0"], "4 values in [-1, 1]"),
                        (["--run", str(runs[0].path), "--repeat", "0"], "at least 1"),
                        (["--run", str(runs[0].path), "--set", "audio.bin=0.05"], "onset bins")):
        out = zrob("play", *args)
        assert out.returncode == 2 and words in out.stderr, out.stderr
        assert len(out.stderr.strip().splitlines()) == 1




def _onsets(capsys, *args: str) -> dict:
    from zrob_imrl import cli

    capsys.readouterr()
    assert cli.main(["onsets", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_saved_takes_carry_their_pattern_time(runs, tmp_path, capsys):
    """zrob onsets on a take that play or train saved finds what they found, without --offset."""
    from zrob_imrl import cli

    run = runs[0]
    capsys.readouterr()
    assert cli.main(["play", "--run", str(run.path), "--action", "0,0,0,0", "--json",
                     "--save-audio", str(tmp_path / "a")]) == 0
    played = json.loads(capsys.readouterr().out)["takes"][0]
    doc = _onsets(capsys, str(tmp_path / "a" / "take_01.wav"), "--midi", str(run.midi))
    assert doc["offset_source"] == "file" and doc["offset"] == pytest.approx(-0.304)
    assert doc["missed"] == played["missed"] == 0 and doc["extra"] == played["extra"]
    assert [o["time"] for o in doc["onsets"]] == pytest.approx([o["time"] for o in played["onsets"]], abs=1e-6)

    trained = train(midi=MIDI, episodes=1, steps=2, seed=3, quiet=True, save_audio=True,
                    overrides=[f"train.runs_dir={tmp_path / 'runs'}"])
    rows = trained.metrics()
    names = sorted(p.name for p in (trained.path / "audio").glob("*.wav"))  # beside the recorded FLACs
    assert names == [f"e{r['episode']:04d}_s{r['step']:03d}.wav" for r in rows] == ["e0001_s001.wav", "e0001_s002.wav"]
    for name, row in zip(names, rows):
        doc = _onsets(capsys, str(trained.path / "audio" / name), "--midi", str(trained.midi))
        assert doc["offset_source"] == "file"
        assert (len(doc["onsets"]), doc["missed"], doc["extra"]) == (row["onsets"], row["missed"], row["extra"])
        assert doc["r_ext"]["matched"] == pytest.approx(row["r_ext"])
