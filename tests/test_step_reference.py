"""The learning problem does not change with speed-ups: takes, onsets, observations, rewards.

``tests/data/step_reference.json`` was written by this file (``python
tests/test_step_reference.py --write``) with the code *before* issue 19's speed-ups
(the plain path).  It holds, for seeded simulated takes of several patterns and
actions with timing jitter and parameter noise on, the SHA-256 of every take's audio,
the onsets of both detection methods (times and strengths, exact float values), the
observation and the extrinsic reward.  The current code must give the same, bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from zrob_imrl import load_config
from zrob_imrl.audio.onsets import detect_onsets
from zrob_imrl.env import DrumEnv

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = ROOT / "tests" / "data" / "step_reference.json"
#: (MIDI file, config overrides, seed): 4 takes each, with the actions below
CASES = [
    ("straight_eighths.mid", [], 0),
    ("syncopated.mid", ["sim.jitter=0.004", "sim.param_noise=0.05"], 3),
    ("triplets.mid", ["sim.jitter=0.002", "sim.param_noise=0.1"], 11),
    ("waltz_3_4.mid", ["sim.param_noise=0.05", "acoustics.noise_level=0.01"], 2),
]
ACTIONS = [[0.0, 0.0, 0.0, 0.0], [0.9, -0.8, 0.3, 0.7], [-1.0, 1.0, -0.6, -0.2], [0.4, 0.4, -0.9, 1.0]]


def steps() -> list[dict]:
    """What the current code makes of the reference takes (same layout as the file)."""
    out = []
    for midi, overrides, seed in CASES:
        cfg = load_config(overrides=[*overrides, f"seed={seed}"])
        env = DrumEnv(cfg, midi=ROOT / "midi" / midi)
        env.reset()
        for a in ACTIONS:
            obs, r, _, _, info = env.step(np.array(a, np.float32))
            take = info["take"]
            rules = detect_onsets(take.audio, take.sr, cfg.onsets.__class__(
                **{**cfg.onsets.__dict__, "method": "rules"}))
            out.append({
                "midi": midi, "action": a,
                "audio_sha256": hashlib.sha256(np.ascontiguousarray(take.audio).tobytes()).hexdigest(),
                "times": info["onsets"].times.tolist(), "strengths": info["onsets"].strengths.tolist(),
                "rules_times": rules.times.tolist(), "rules_strengths": rules.strengths.tolist(),
                "obs": obs.astype(float).tolist(), "r_ext": float(r),
            })
        env.close()
    return out


@pytest.fixture(scope="module")
def now() -> list[dict]:
    return steps()


def test_reference_covers_onsets_of_every_kind():
    ref = json.loads(REFERENCE.read_text())
    assert len(ref) == len(CASES) * len(ACTIONS)
    assert sum(len(x["times"]) for x in ref) > 50 and all(len(x["times"]) for x in ref)


@pytest.mark.parametrize("i", range(len(CASES) * len(ACTIONS)))
def test_takes_onsets_observations_and_rewards_equal_the_plain_path(now, i):
    ref = json.loads(REFERENCE.read_text())[i]
    got = now[i]
    assert got["audio_sha256"] == ref["audio_sha256"]  # the same take
    for key in ("times", "strengths", "rules_times", "rules_strengths", "obs", "r_ext"):
        assert got[key] == ref[key], key  # exactly: float lists compare bit for bit


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/test_step_reference.py --write   (only with the plain path checked out)")
    REFERENCE.write_text(json.dumps(steps(), indent=1) + "\n")
    print(f"wrote {REFERENCE}")


def test_fast_pieces_equal_their_plain_forms_on_the_same_audio():
    """The pieces behind the speed-ups against the plain computations they replace."""
    import scipy.ndimage as ndi

    from zrob_imrl.audio import onsets as O

    cfg = load_config(overrides=["sim.jitter=0.004", "sim.param_noise=0.05"])
    env = DrumEnv(cfg, midi=ROOT / "midi" / "syncopated.mid")
    take = env.step(np.array([0.5, -0.5, 0.2, 0.9], np.float32))[4]["take"]
    y, sr, p = take.audio, take.sr, cfg.onsets
    n = len(y)
    # the whole take's high-passed envelope, as the timing step made it before
    plain = ndi.maximum_filter1d(np.abs(np.diff(y, prepend=y[:1])), max(1, int(round(0.0005 * sr))),
                                 mode="nearest")
    w = O._waveform(y, sr)
    rng = np.random.default_rng(0)
    spans = [(0, 30), (0, n), (n - 40, n), (-50, 100), (n - 100, n + 50), (5, 6), (1, 23)]
    spans += [(int(a), int(a) + int(rng.integers(1, 600))) for a in rng.integers(0, n, 200)]
    for a, b in spans:
        assert np.array_equal(w.hp(a, b), plain[max(0, a):min(n, b)]), (a, b)
    # a take's fine flux peaks in one batch, and one by one
    o = O.detect_onsets(y, sr, p)
    centres = np.round(o.times * sr).astype(int)
    fine_spans = [(max(0, c - 265), min(n, c + 265)) for c in centres] + [(0, 10), (n - 5, n)]
    assert O._fine_peaks(w, fine_spans, p) == [O._fine_peak(w, a, b, p) for a, b in fine_spans]
    # window maxima as one gather, and as the loop over candidates
    e = O.onset_envelope(y, sr, p)
    idx = np.array([0, 3, len(e.env) - 2, len(e.env) - 1, 100])
    assert np.array_equal(O._window_max(e.power, idx, p.lag + 2),
                          np.stack([e.power[:, i:i + p.lag + 2].max(axis=1) for i in idx], axis=1))
    env.close()
