"""Capture through the real PortAudio/ALSA path, with an ALSA PCM the test defines.

The test writes an asoundrc with a ``file`` PCM whose capture side reads a raw file the
test made (``infile``), over ALSA's ``null`` device: no sound card is needed, and every
sample that PortAudio delivers can be checked.  Each case runs in a fresh Python so that
PortAudio reads that asoundrc when it starts.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from alsafile import write_asoundrc

SR = 44100


@pytest.fixture
def alsa_home(tmp_path):
    n = SR * 4
    # a ramp, every sample known; float32 because the recorder asks PortAudio for float32
    # and ALSA's null device accepts that format as it is
    signal = (((np.arange(n) % 2000) - 1000) / 2048.0).astype("<f4")
    return write_asoundrc(tmp_path, signal)


def run_py(home, code: str) -> dict:
    env = dict(os.environ, HOME=str(home))
    env.pop("ALSA_CONFIG_PATH", None)
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                         text=True, env=env, timeout=900)   # a hang guard, not a time budget
    if out.returncode != 0:
        pytest.fail(out.stderr)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.needs("portaudio")
def test_records_exact_samples_with_adc_times(alsa_home):
    res = run_py(alsa_home, """
        import json, numpy as np
        from zrob_imrl.audio.capture import Recorder, input_devices
        with Recorder("zrobtest", sr=44100, channels=1) as rec:
            a = rec.record(0.5)
            now = rec.now()
            b = rec.record(0.25)
        print(json.dumps({"devices": [d["name"] for d in input_devices()],
                          "a": a.audio[:, 0].tolist(), "b_len": len(b.audio), "a_t0": a.t0,
                          "b_t0": b.t0, "now": now, "bad": [a.bad, b.bad]}))
    """)
    assert any("zrobtest" in d for d in res["devices"])
    a = np.array(res["a"])
    assert len(a) == SR // 2 and res["b_len"] == SR // 4
    # consecutive samples of the ramp, in order, none lost or repeated
    ints = np.round(a * 2048).astype(int)
    steps = np.diff(ints)
    assert np.all((steps == 1) | (steps == -1999))
    assert res["a_t0"] > 0 and res["b_t0"] >= res["a_t0"] and res["bad"] == [False, False]


@pytest.mark.needs("portaudio")
def test_an_open_ended_take_records_past_its_planned_length_without_a_gap(alsa_home):
    # planned 0.1 s, told at the end to reach 0.6 s after its first sample: the buffer
    # grows in the callback, every sample of the ramp in order; a later `until` that the
    # planned length already covers keeps the planned length
    res = run_py(alsa_home, """
        import json, time
        from zrob_imrl.audio.capture import Recorder
        with Recorder("zrobtest", sr=44100) as rec:
            rec.start_take(0.1, open_end=True)
            time.sleep(0.4)
            long = rec.finish_take(until=rec.now() + 0.2)
            rec.start_take(0.3, open_end=True)
            short = rec.finish_take(until=rec.now() - 1.0)
            rec.start_take(0.1, open_end=True)
            rec.cancel_take()
            after = rec.record(0.1)
        print(json.dumps({"a": long.audio[:, 0].tolist(), "short": len(short.audio), "after": len(after.audio)}))
    """)
    ints = np.round(np.array(res["a"]) * 2048).astype(int)
    assert len(ints) >= 0.55 * SR
    assert np.all((np.diff(ints) == 1) | (np.diff(ints) == -1999))
    assert res["short"] == int(round(0.3 * SR)) and res["after"] == int(round(0.1 * SR))


@pytest.mark.needs("portaudio")
def test_missing_device_lists_inputs(alsa_home):
    res = run_py(alsa_home, """
        import json
        from zrob_imrl.audio.capture import Recorder
        from zrob_imrl.errors import AudioError
        try:
            Recorder("no such microphone").open()
            print(json.dumps({"error": None}))
        except AudioError as e:
            print(json.dumps({"error": str(e)}))
    """)
    assert res["error"].startswith("no audio input device named 'no such microphone'")
    assert "zrobtest" in res["error"]


@pytest.mark.needs("portaudio")
def test_overflow_marks_the_take_bad(alsa_home):
    # PortAudio reports lost input with the paInputOverflow flag; ALSA's null device never
    # overruns, so the flag is handed to the recorder's real callback as PortAudio would.
    res = run_py(alsa_home, """
        import json, numpy as np, sounddevice as sd
        from zrob_imrl.audio.capture import Recorder
        with Recorder("zrobtest", sr=44100) as rec:
            rec.start_take(0.1)
            class T: inputBufferAdcTime = 1.0
            rec._callback(np.zeros((512, 1), np.float32), 512, T, sd.CallbackFlags(2))
            take = rec.finish_take()
        print(json.dumps({"bad": take.bad, "overflows": take.overflows}))
    """)
    assert res["bad"] is True and res["overflows"] >= 1


@pytest.mark.parametrize("ext", [".wav", ".flac"])
def test_save_round_trip(tmp_path, ext):
    import soundfile as sf

    from zrob_imrl.audio.capture import Recording

    audio = (np.sin(np.arange(4410) / 7.0) * 0.5).astype(np.float32)[:, None]
    path = Recording(audio, SR, 0.0).save(tmp_path / f"take{ext}")
    back, sr = sf.read(path, dtype="float32", always_2d=True)
    assert sr == SR and back.shape == audio.shape
    np.testing.assert_allclose(back, audio, atol=1e-6 if ext == ".wav" else 2e-7 * 2 ** 8)


def test_save_rejects_other_formats(tmp_path):
    from zrob_imrl.audio.capture import save_audio
    from zrob_imrl.errors import AudioError

    with pytest.raises(AudioError, match=".wav or .flac"):
        save_audio(tmp_path / "x.mp3", np.zeros(10), SR)


@pytest.mark.parametrize("ext", [".wav", ".flac"])
def test_save_stores_the_pattern_time_of_the_first_sample(tmp_path, ext):
    import soundfile as sf

    from zrob_imrl.audio.capture import audio_t0, save_audio

    audio = np.zeros(441, np.float32)
    path = save_audio(tmp_path / f"take{ext}", audio, SR, t0=-0.3)
    assert audio_t0(path) == pytest.approx(-0.3, abs=1e-9)
    assert len(sf.read(path)[0]) == len(audio)      # the samples are unchanged by the tag
    plain = tmp_path / f"plain{ext}"
    sf.write(plain, audio, SR)                       # written by another program: no offset
    assert audio_t0(plain) is None
    assert audio_t0(save_audio(tmp_path / f"no_t0{ext}", audio, SR)) is None
