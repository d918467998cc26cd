"""A seeded run does not change with speed-ups: its metrics.jsonl and final state, byte for byte.

``tests/data/run_reference.json`` was written by this file (``python
tests/test_run_reference.py --write``) from main *before* issue 19's learning and
checkpoint speed-ups (the plain path).  For a few short seeded runs on the simulated rig
(intrinsic; one with a replay ring smaller than the run, so it wraps and batches repeat
rows; one with warm-up, a start offset, Gaussian noise and a normalised IAC reward) it
holds every line of ``metrics.jsonl`` as written (rewards, losses, Q) and the SHA-256 of
every tensor of the final checkpoint's agent and internal model (networks, targets, Adam
moments and step counts).  The current code must give the same bytes.
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = ROOT / "tests" / "data" / "run_reference.json"
#: (name, MIDI file, seed, episodes, steps, config overrides)
CASES = [
    ("paper", "straight_eighths.mid", 5, 3, 6, []),
    ("small-ring", "syncopated.mid", 9, 3, 5, ["agent.buffer_size=7", "agent.batch_size=16",
                                               "sim.jitter=0.003", "sim.param_noise=0.05"]),
    ("warmup-iac", "triplets.mid", 2, 2, 6, ["agent.warmup_steps=3", "agent.start_offset=0.5",
                                             "agent.noise=gaussian", "curiosity.kind=iac",
                                             "curiosity.window=2", "curiosity.normalize=true",
                                             "agent.gradient_steps=2"]),
]


def _tensors(x, prefix: str = ""):
    """Every tensor in a nested state dict, with a path name, in a fixed order."""
    if isinstance(x, torch.Tensor):
        yield prefix, x
    elif isinstance(x, dict):
        for k in sorted(x, key=str):
            yield from _tensors(x[k], f"{prefix}/{k}")
    elif isinstance(x, (list, tuple)):
        for i, v in enumerate(x):
            yield from _tensors(v, f"{prefix}/{i}")


def state_digest(state: dict) -> dict[str, str]:
    """SHA-256 of each tensor's dtype, shape and bytes, plus the plain values, by name."""
    out = {}
    for name, t in _tensors(state):
        t = t.detach().contiguous()
        h = hashlib.sha256(f"{t.dtype} {tuple(t.shape)}".encode())
        h.update(t.numpy().tobytes())
        out[name] = h.hexdigest()
    return out


def run_case(name: str, midi: str, seed: int, episodes: int, steps: int, overrides: list[str]) -> dict:
    from zrob_imrl.agent import load_state
    from zrob_imrl.train import train

    with tempfile.TemporaryDirectory() as tmp:
        run = train(midi=ROOT / "midi" / midi, intrinsic=True, episodes=episodes, steps=steps, seed=seed,
                    quiet=True, overrides=[f"train.runs_dir={tmp}", "train.record=false", *overrides])
        lines = (run.path / "metrics.jsonl").read_text().splitlines()
        state = load_state(run.path / "checkpoint.pt", "zrob-run")
    agent = {k: v for k, v in state["agent"].items() if k in (
        "actor", "critic", "actor_target", "critic_target", "actor_opt", "critic_opt", "noise")}
    return {"name": name, "metrics": lines,
            "agent": state_digest(agent), "curiosity": state_digest(
                {k: state["curiosity"][k] for k in ("model", "opt", "memory")}),
            "rng": json.loads(json.dumps(state["agent"]["rng"])),
            "steps": state["agent"]["steps"], "n_updates": state["agent"]["n_updates"]}


@pytest.fixture(scope="module")
def reference() -> dict[str, dict]:
    return {r["name"]: r for r in json.loads(REFERENCE.read_text())}


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_a_seeded_run_gives_the_plain_paths_bytes(case, reference):
    ref = reference[case[0]]
    got = run_case(*case)
    assert len(got["metrics"]) == case[3] * case[4]
    assert got["metrics"] == ref["metrics"]  # every metrics.jsonl line, byte for byte
    assert got["agent"] == ref["agent"]  # networks, targets, Adam moments after the run
    assert got["curiosity"] == ref["curiosity"]
    assert (got["rng"], got["steps"], got["n_updates"]) == (ref["rng"], ref["steps"], ref["n_updates"])


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/test_run_reference.py --write   (only with the plain path checked out)")
    REFERENCE.write_text(json.dumps([run_case(*c) for c in CASES], indent=1) + "\n")
    print(f"wrote {REFERENCE}")
