"""``zrob calibrate``: "stored" only when it stored; ``--save`` keeps every comment."""

from __future__ import annotations

import pytest
import yaml

from zrob_imrl import load_config
from zrob_imrl.calibrate import save_latency

COMMENTED = """\
# my rig, calibrated in room 2
rig: can   # the CAN arms

audio:   # the microphone
  device: ''   # mic
# a comment at column 0 inside the audio section
  latency: 0.001      # measured 2026-01-05, keep this note
  pre_roll: 0.3  # s
  nested:
    latency: 7   # not audio.latency
robot:
  lead: 0.1  # s
# the end
"""


def test_save_keeps_every_comment_and_byte_but_the_value(tmp_path):
    f = tmp_path / "rig.yaml"
    f.write_text(COMMENTED)
    save_latency(f, 0.0123)
    before, after = COMMENTED.splitlines(), f.read_text().splitlines()
    assert len(after) == len(before)
    changed = [(a, b) for a, b in zip(before, after) if a != b]
    assert changed == [("  latency: 0.001      # measured 2026-01-05, keep this note",
                        "  latency: 0.012300      # measured 2026-01-05, keep this note")]
    doc = yaml.safe_load(f.read_text())
    assert doc["audio"]["latency"] == pytest.approx(0.0123) and doc["audio"]["nested"]["latency"] == 7


def test_save_adds_latency_to_an_audio_section_without_it(tmp_path):
    f = tmp_path / "rig.yaml"
    f.write_text("audio:\n    device: ''  # mic\n\n# robot next\nrobot:\n  lead: 0.1\n")
    save_latency(f, 0.02)
    assert f.read_text() == ("audio:\n    device: ''  # mic\n    latency: 0.020000  # written by zrob calibrate\n"
                             "\n# robot next\nrobot:\n  lead: 0.1\n")
    assert load_config(f).audio.latency == pytest.approx(0.02)
    g = tmp_path / "bare.yaml"
    g.write_text("rig: can  # arms\n")
    save_latency(g, 0.03)
    assert g.read_text().startswith("rig: can  # arms\n") and load_config(g).audio.latency == pytest.approx(0.03)


def test_shipped_config_keeps_its_comments(root, tmp_path):
    f = tmp_path / "zrob_can.yaml"
    text = (root / "configs" / "zrob_can.yaml").read_text()
    f.write_text(text)
    save_latency(f, 0.0071)
    before, after = text.splitlines(), f.read_text().splitlines()
    changed = [(a, b) for a, b in zip(before, after) if a != b]
    assert len(after) == len(before) and len(changed) == 1
    old, new = changed[0]
    assert old.split("#", 1)[1] == new.split("#", 1)[1] and "latency: 0.007100" in new


def test_cli_says_stored_only_when_it_stored(tmp_path, capsys):
    from zrob_imrl import cli

    f = tmp_path / "rig.yaml"
    f.write_text("audio:\n  latency: 0.5   # mine\n")
    # the simulated rig's mean offset is negative: clipped to 0, and said so
    assert cli.main(["calibrate", "--strokes", "1", "--config", str(f)]) == 0
    out = capsys.readouterr().out
    assert "stored" not in out and "clipped to 0.000000 s" in out
    assert "use it: --set audio.latency=0.000000" in out and "--save" in out
    assert f.read_text() == "audio:\n  latency: 0.5   # mine\n"
    assert cli.main(["calibrate", "--strokes", "1", "--config", str(f), "--save"]) == 0
    out = capsys.readouterr().out
    assert f"stored audio.latency = 0.000000 s in {f}" in out
    assert f.read_text() == "audio:\n  latency: 0.000000   # mine\n"
