"""A seeded run does not change with speed-ups: its metrics.jsonl and final state, byte for byte.

The reference is what the *plain path* gives: main at ``PLAIN_COMMIT``, before issue 19's
learning and checkpoint speed-ups.  For a few short seeded runs on the simulated rig
(intrinsic; one with a replay ring smaller than the run, so it wraps and batches repeat
rows; one with warm-up, a start offset, Gaussian noise and a normalised IAC reward) it
holds every line of ``metrics.jsonl`` as written (rewards, losses, Q) and the SHA-256 of
every tensor of the final checkpoint's agent and internal model (networks, targets, Adam
moments and step counts).  The current code must give the same bytes.

The bytes of a float computation depend on the machine (which BLAS kernels torch picks
on its CPU, and so the order of the additions), so the reference holds only on the kind
of machine it was made on.  ``tests/data/run_reference.json`` records that machine; on
another one the test makes the reference itself, by running the same cases on the plain
path's source taken from git (``git archive PLAIN_COMMIT``), on this machine, in a
subprocess.  ``python tests/test_run_reference.py --write`` rewrites the file so.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = ROOT / "tests" / "data" / "run_reference.json"
#: main before issue 19's learning and checkpoint speed-ups
PLAIN_COMMIT = "5faf268c080c2d38e13a3e32e86a0e885ad5490e"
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

    from zrob_imrl.audio import onset_model

    # the plain path's code shipped one onset model, which the package keeps by this name
    # since the shipped one changed (onset_model.SHIPPED): the same detector on both sides
    detector = ["onsets.model=shipped:1"] if hasattr(onset_model, "SHIPPED") else []
    with tempfile.TemporaryDirectory() as tmp:
        run = train(midi=ROOT / "midi" / midi, intrinsic=True, episodes=episodes, steps=steps, seed=seed,
                    quiet=True, overrides=[f"train.runs_dir={tmp}", "train.record=false", *detector, *overrides])
        lines = (run.path / "metrics.jsonl").read_text().splitlines()
        state = load_state(run.path / "checkpoint.pt", "zrob-run")
    agent = {k: v for k, v in state["agent"].items() if k in (
        "actor", "critic", "actor_target", "critic_target", "actor_opt", "critic_opt", "noise")}
    return {"name": name, "metrics": lines,
            "agent": state_digest(agent), "curiosity": state_digest(
                {k: state["curiosity"][k] for k in ("model", "opt", "memory")}),
            "rng": json.loads(json.dumps(state["agent"]["rng"])),
            "steps": state["agent"]["steps"], "n_updates": state["agent"]["n_updates"]}


def machine() -> dict[str, str]:
    """What decides the rounding of this machine's float kernels."""
    import numpy

    cpu = platform.processor()
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                   if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cpu": cpu, "arch": platform.machine(), "capability": torch.backends.cpu.get_cpu_capability(),
            "torch": torch.__version__, "numpy": numpy.__version__}


def plain_reference() -> list[dict]:
    """The cases run on this machine by the plain path's source (``PLAIN_COMMIT`` from git)."""
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", PLAIN_COMMIT, "src"], capture_output=True)
        if archive.returncode != 0:
            pytest.fail(f"the reference was made on another machine, and the plain path ({PLAIN_COMMIT[:7]}) "
                        f"is not in this clone's history to make it here: {archive.stderr.decode().strip()}")
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        env = {**os.environ, "PYTHONPATH": os.path.join(tmp, "src")}
        out = subprocess.run([sys.executable, __file__, "--emit"], capture_output=True, text=True, env=env, cwd=tmp)
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout)


@pytest.fixture(scope="module")
def reference() -> dict[str, dict]:
    doc = json.loads(REFERENCE.read_text())
    cases = doc["cases"] if doc.get("machine") == machine() else plain_reference()
    return {r["name"]: r for r in cases}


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
    if sys.argv[1:] == ["--emit"]:  # in plain_reference's subprocess: the cases on the code it imports
        import zrob_imrl

        assert not Path(zrob_imrl.__file__).is_relative_to(ROOT), "--emit must import the plain path's source"
        print(json.dumps([run_case(*c) for c in CASES]))
    elif sys.argv[1:] == ["--write"]:
        REFERENCE.write_text(json.dumps({"machine": machine(), "commit": PLAIN_COMMIT, "cases": plain_reference()},
                                        indent=1) + "\n")
        print(f"wrote {REFERENCE}")
    else:
        sys.exit("usage: python tests/test_run_reference.py --write   (the plain path's cases, made on this machine)")
