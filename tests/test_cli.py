"""The zrob command as a user runs it: real processes, exit codes, one-line errors."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from midibytes import END, midi

ZROB = [shutil.which("zrob")] if shutil.which("zrob") else [sys.executable, "-m", "zrob_imrl"]


def run(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([*ZROB, *args], capture_output=True, text=True, cwd=cwd, timeout=120)


def test_help_lists_the_commands():
    out = run("--help")
    assert out.returncode == 0
    for cmd in ("train", "play", "midi", "sim", "onsets", "devices"):
        assert cmd in out.stdout


def test_midi_json(root):
    out = run("midi", str(root / "midi" / "straight_eighths.mid"), "--json")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["duration"] == pytest.approx(1.0)
    assert [n["time"] for n in doc["notes"]] == pytest.approx([i * 0.125 for i in range(8)])
    assert [n["arm"] for n in doc["notes"]] == ["right", "left"] * 4
    assert all(n["velocity"] == 90 for n in doc["notes"])
    assert set(doc["notes"][0]) == {"time", "velocity", "arm"}


def test_midi_table_and_set_override(root):
    out = run("midi", str(root / "midi" / "triplets.mid"), "--set", "pattern.note_map={38: left, 40: left}")
    assert out.returncode == 0, out.stderr
    assert "right" not in out.stdout and out.stdout.count("left") == 6


def test_midi_too_close_warns_on_one_line_or_fails_when_strict(tmp_path):
    from zrob_imrl.score import write_midi

    f = tmp_path / "flam.mid"
    write_midi(f, [(0.0, 38, 100), (0.04, 38, 100), (0.5, 40, 100)], 1.0, note_length=0.01)
    out = run("midi", str(f))
    assert out.returncode == 0, out.stderr
    assert out.stderr.startswith("zrob midi: warning: ") and len(out.stderr.strip().splitlines()) == 1
    assert "0.000 s and 0.040 s" in out.stderr and "arm right" in out.stderr
    assert out.stdout.count("right") == 2  # the notes are still listed
    out = run("midi", str(f), "--json")
    assert out.returncode == 0 and len(json.loads(out.stdout)["notes"]) == 3 and "warning" in out.stderr
    out = run("midi", str(f), "--set", "pattern.strict=true")
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.startswith("zrob midi: error: ") and len(out.stderr.strip().splitlines()) == 1
    assert "closer than the arm can strike" in out.stderr


@pytest.mark.parametrize("content, words", [
    (b"not midi at all" * 10, "not a MIDI file"),
    (midi(0, 96, [(0, b"\x99\x26\x64"), (96, END)])[:-5], "truncated"),
    (midi(0, 96, [(0, b"\xff\x01\x01a"), (96, END)]), "no playable notes"),
    (midi(0, 96, [(0, b"\x99\x26\x64"), (96 * 10, END)]), "longer than the window"),
])
def test_bad_midi_one_line_exit_2(tmp_path, content, words):
    f = tmp_path / "bad.mid"
    f.write_bytes(content)
    out = run("midi", str(f))
    assert out.returncode == 2
    assert words in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr
    assert out.stdout == ""


@pytest.mark.parametrize("args, words", [
    (["--set", "pattern.windw=2"], "did you mean 'pattern.window'"),
    (["--set", "pattern.window=99"], "outside [0.1, 30] s"),
    (["--config", "/nonexistent/c.yaml"], "not found"),
])
def test_bad_config_one_line_exit_2(root, args, words):
    out = run("midi", str(root / "midi" / "triplets.mid"), *args)
    assert out.returncode == 2 and words in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_config_command_shows_overrides():
    out = run("config", "--set", "train.episodes=12")
    assert out.returncode == 0 and "episodes: 12" in out.stdout


def test_unknown_command_and_missing_argument_exit_2():
    assert run("fly").returncode == 2
    out = run("midi")
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1


def test_import_needs_no_hardware_libraries():
    code = ("import sys, zrob_imrl; bad = [m for m in ('sounddevice', 'serial', 'can', 'torch') "
            "if m in sys.modules]; print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "[]", out.stderr


def test_sim_json_audio_and_plot(root, tmp_path):
    import soundfile as sf

    wav, png = tmp_path / "take.wav", tmp_path / "take.png"
    out = run("sim", "--midi", str(root / "midi" / "waltz_3_4.mid"), "--action", "0.2,0.1,-0.3,0.9",
              "--json", "--audio", str(wav), "--plot", str(png))
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    times = [h["time"] for h in doc["hits"]]
    assert times == sorted(times) and len(times) >= len(doc["notes"]) == 4
    assert {h["arm"] for h in doc["hits"]} == {"right", "left"}
    assert all(h["velocity"] > 0 for h in doc["hits"])
    info = sf.info(str(wav))
    assert info.samplerate == 44100 and info.duration == pytest.approx(1.8, abs=1e-3)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sim_params_and_errors(root):
    midi_file = str(root / "midi" / "triplets.mid")
    out = run("sim", "--midi", midi_file, "--params", "8,0.6,6,0.7", "--json")
    assert out.returncode == 0, out.stderr
    strokes = json.loads(out.stdout)["strokes"]
    assert {(s["arm"], s["f"], s["A"]) for s in strokes} == {("right", 8.0, 0.6), ("left", 6.0, 0.7)}
    for args, words in ((["--action", "0,0,2,0"], "[-1, 1]"), (["--params", "13,0.6,6,0.7"], "f = 13.0"),
                        (["--params", "8,0.6"], "--params needs f,A for each arm")):
        bad = run("sim", "--midi", midi_file, *args)
        assert bad.returncode == 2 and words in bad.stderr
        assert len(bad.stderr.strip().splitlines()) == 1


def test_devices_without_portaudio_lists_the_rest(tmp_path):
    """No PortAudio on the machine: `zrob devices` still lists serial ports and CAN
    interfaces, says why audio is unavailable, and exits 0.  The stand-in module raises
    what sounddevice raises when libportaudio2 is not installed."""
    (tmp_path / "sounddevice.py").write_text("raise OSError('PortAudio library not found')\n")
    env = {**__import__("os").environ, "PYTHONPATH": str(tmp_path)}
    for json_flag in ([], ["--json"]):
        out = subprocess.run([sys.executable, "-m", "zrob_imrl", "devices", *json_flag], capture_output=True,
                             text=True, env=env, timeout=120)
        assert out.returncode == 0, out.stderr
        if json_flag:
            doc = json.loads(out.stdout)
            assert doc["audio_inputs"] == [] and "libportaudio2" in doc["audio_error"]
            assert isinstance(doc["serial_ports"], list) and isinstance(doc["can_interfaces"], list)
        else:
            assert "audio inputs: unavailable: PortAudio is not available" in out.stdout
            assert "serial ports" in out.stdout and "CAN interfaces" in out.stdout


def _onsets_json(capsys, *args: str) -> dict:
    from zrob_imrl import cli

    capsys.readouterr()
    assert cli.main(["onsets", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_onsets_reads_the_offset_that_sim_wrote_into_the_wav(root, tmp_path, capsys):
    import soundfile as sf

    from zrob_imrl import cli

    midi_file = str(root / "midi" / "straight_eighths.mid")
    wav = tmp_path / "take.wav"
    assert cli.main(["sim", "--midi", midi_file, "--audio", str(wav)]) == 0
    doc = _onsets_json(capsys, str(wav), "--midi", midi_file)
    assert doc["offset_source"] == "file" and doc["offset"] == pytest.approx(-0.304)  # pre-roll + latency
    assert doc["missed"] == 0 and doc["extra"] == 0
    assert cli.main(["onsets", str(wav), "--midi", midi_file]) == 0
    assert "pattern time of the first sample: -0.304 s (from the file)" in capsys.readouterr().out
    # an explicit --offset wins
    zero = _onsets_json(capsys, str(wav), "--midi", midi_file, "--offset", "0")
    assert zero["offset_source"] == "option" and zero["offset"] == 0.0 and zero["missed"] > 0
    assert [o["time"] for o in zero["onsets"]] == pytest.approx([o["time"] + 0.304 for o in doc["onsets"]])
    # the same samples written by another program: no offset in the file, 0 as before
    audio, sr = sf.read(wav)
    sf.write(tmp_path / "plain.wav", audio, sr)
    plain = _onsets_json(capsys, str(tmp_path / "plain.wav"), "--midi", midi_file)
    assert plain["offset_source"] == "default" and plain["offset"] == 0.0
    assert [o["time"] for o in plain["onsets"]] == pytest.approx([o["time"] for o in zero["onsets"]])
    assert cli.main(["onsets", str(tmp_path / "plain.wav")]) == 0
    assert "pattern time of the first sample: 0.000 s (the file does not say; default)" in capsys.readouterr().out


def test_onsets_of_silence_say_n_a_not_nan(root, tmp_path, capsys):
    import soundfile as sf

    from zrob_imrl import cli

    midi_file = str(root / "midi" / "straight_eighths.mid")
    sf.write(tmp_path / "silence.wav", np.zeros(44100), 44100)
    assert cli.main(["onsets", str(tmp_path / "silence.wav"), "--midi", midi_file]) == 0
    out = capsys.readouterr().out
    assert "mean timing error n/a" in out and "missed 8" in out
    assert "nan" not in out.lower()
    doc = _onsets_json(capsys, str(tmp_path / "silence.wav"), "--midi", midi_file)
    assert doc["timing_error_ms"] is None and doc["onsets"] == []


def test_onsets_say_when_a_file_in_digital_silence_is_heard_over_a_noise_floor(root, tmp_path, capsys):
    """A rendered snare between exact zeros is heard over the detector's floor, and the output
    says so (docs/onsets.md, "Digital silence"); a simulated take, with its room noise, is not."""
    import soundfile as sf

    from zrob_imrl import cli

    wav = tmp_path / "take.wav"
    assert cli.main(["sim", "--midi", str(root / "midi" / "triplets.mid"), "--audio", str(wav)]) == 0
    capsys.readouterr()
    assert _onsets_json(capsys, str(wav))["noise_floor"] is False
    y, sr = sf.read(wav, dtype="float32")
    y[np.abs(y) < 0.05] = 0.0                                             # gated: exact zeros between the strokes
    sf.write(tmp_path / "gated.wav", y, sr, subtype="FLOAT")
    doc = _onsets_json(capsys, str(tmp_path / "gated.wav"))
    assert doc["noise_floor"] is True and len(doc["onsets"]) > 0
    assert cli.main(["onsets", str(tmp_path / "gated.wav")]) == 0
    assert "digital silence: heard over a noise floor 50 dB under its peak" in capsys.readouterr().out
    assert _onsets_json(capsys, str(tmp_path / "gated.wav"), "--set", "onsets.method=rules")["noise_floor"] is False


def test_onsets_print_strengths_with_their_unit(root, tmp_path, capsys):
    from zrob_imrl import cli

    wav, png = tmp_path / "take.wav", tmp_path / "take.png"
    assert cli.main(["sim", "--midi", str(root / "midi" / "triplets.mid"), "--audio", str(wav)]) == 0
    capsys.readouterr()
    assert cli.main(["onsets", str(wav), "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "strength (amplitude, full scale 1)" in out
    doc = _onsets_json(capsys, str(wav))
    assert doc["strength_unit"] == "amplitude, full scale 1"
    printed = [float(line.split()[1]) for line in out.splitlines()[3:] if line.startswith("  ") and "s" not in line]
    assert printed == pytest.approx([o["strength"] for o in doc["onsets"]], abs=5e-4)
    assert 0 < max(printed) <= 1.0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
