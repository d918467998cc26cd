"""Seeds trained together (zrob_imrl.group) make the very runs they make alone, and resume."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from zrob_imrl.agent import load_state
from zrob_imrl.group import Seat, train_group
from zrob_imrl.train import Run, train

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from test_run_reference import state_digest  # noqa: E402

SEEDS = (5, 6, 7)
COMMON = ("train.intrinsic=true", "train.record=false")


def _sets(seed: int, episodes: int, steps: int, extra=()) -> tuple[str, ...]:
    return (*COMMON, f"train.episodes={episodes}", f"train.steps={steps}", f"seed={seed}", *extra)


def _files(path: Path) -> dict:
    """What a run leaves: every metrics line, best.json, the final policy and the
    checkpoint's agent and internal model (every tensor, Adam moments included)."""
    state = load_state(path / "checkpoint.pt", "zrob-run")
    policy = load_state(path / "policy.pt", "ddpg") if (path / "policy.pt").exists() else None
    info = Run(path).info
    return {"metrics": (path / "metrics.jsonl").read_text(), "best": (path / "best.json").read_text(),
            "agent": state_digest({k: v for k, v in state["agent"].items() if isinstance(v, (dict, torch.Tensor))}),
            "rng": state["agent"]["rng"], "curiosity": state_digest(state["curiosity"]),
            "policy": None if policy is None else state_digest(policy),
            "status": info["status"], "steps_done": info["steps_done"],
            "obs": state["obs"], "rig_takes": state["rig_takes"]}


def _alone(tmp: Path, midi: str, sets) -> Path:
    return train(midi=ROOT / "midi" / midi, overrides=sets, quiet=True, run_dir=tmp).path


def test_a_run_made_here_and_trained_on_another_thread_is_the_run_made_and_trained_here(tmp_path):
    """torch's number of threads is each thread's own (OpenMP's and MKL's): a group makes
    its seeds' trainers on the main thread and runs their loops on threads of their own,
    which computed with as many threads as the machine has cores, and MKL's small products
    then add in another order: a group's seed matched its single run only while the machine
    was busy.  The loop sets its own (``train.threads``) wherever it runs."""
    import threading

    from zrob_imrl.config import load_config
    from zrob_imrl.train import new_trainer

    sets = _sets(5, 2, 5)
    main = _alone(tmp_path / "main", "straight_eighths.mid", sets)
    trainer, lock = new_trainer(ROOT / "midi" / "straight_eighths.mid", load_config(None, sets),
                                tmp_path / "thread", quiet=True)
    done: list = []

    def loop() -> None:
        torch.set_num_threads(2)  # what a new thread computes with on 2 cores, unless told
        with lock:
            done.append(trainer.train())

    t = threading.Thread(target=loop)
    t.start()
    t.join()
    assert done and _files(tmp_path / "thread") == _files(main)


@pytest.mark.parametrize("midi, episodes, steps, extra", [
    ("straight_eighths.mid", 2, 5, ()),
    ("triplets.mid", 2, 4, ("agent.warmup_steps=3", "agent.noise=gaussian", "curiosity.kind=iac",
                            "curiosity.window=2", "curiosity.normalize=true", "agent.gradient_steps=2",
                            "agent.buffer_size=6", "agent.batch_size=8")),
])
def test_a_group_of_seeds_makes_each_seeds_own_run_byte_for_byte(tmp_path, midi, episodes, steps, extra):
    alone = {s: _alone(tmp_path / f"alone-{s}", midi, _sets(s, episodes, steps, extra)) for s in SEEDS}
    seats = [Seat(tmp_path / f"group-{s}", ROOT / "midi" / midi, None, _sets(s, episodes, steps, extra))
             for s in SEEDS]
    results = train_group(seats)
    assert all(isinstance(r, Run) for r in results), results
    for s in SEEDS:
        assert _files(tmp_path / f"group-{s}") == _files(alone[s]), s


def test_seeds_at_different_takes_train_together_as_each_alone(tmp_path):
    """Seed 6 went on alone for an episode, so the group starts with its seeds at different
    takes: the others learn in batches of their own until they reach it, and every run
    ends as the uninterrupted single run."""
    midi = "syncopated.mid"
    alone = {s: _alone(tmp_path / f"alone-{s}", midi, _sets(s, 3, 4)) for s in SEEDS}
    seats = [Seat(tmp_path / f"group-{s}", ROOT / "midi" / midi, None, _sets(s, 1, 4)) for s in SEEDS]
    assert all(isinstance(r, Run) for r in train_group(seats))
    train(resume=tmp_path / "group-6", episodes=2, quiet=True)
    results = train_group([Seat(tmp_path / f"group-{s}", episodes=3) for s in SEEDS])
    assert all(isinstance(r, Run) for r in results), results
    for s in SEEDS:
        assert _files(tmp_path / f"group-{s}") == _files(alone[s]), s


_GROUP = """
import sys
from zrob_imrl.group import Seat, train_group
midi, out, *sets = sys.argv[1:]
seeds = [5, 6, 7]
train_group([Seat(f"{out}/group-{s}", midi, None, tuple(sets) + (f"seed={s}",)) for s in seeds])
"""


def test_a_group_killed_mid_run_resumes_as_a_group_and_alone(tmp_path):
    """SIGKILL in the second episode; then seed 5 resumes alone (``zrob train --resume``) and
    the other two as a group: every run ends as its uninterrupted single run."""
    midi, episodes, steps = "straight_eighths.mid", 3, 4
    alone = {s: _alone(tmp_path / f"alone-{s}", midi, _sets(s, episodes, steps)) for s in SEEDS}
    sets = [x for x in _sets(0, episodes, steps) if not x.startswith("seed=")]
    proc = subprocess.Popen([sys.executable, "-c", _GROUP, str(ROOT / "midi" / midi), str(tmp_path), *sets],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    metrics = [tmp_path / f"group-{s}" / "metrics.jsonl" for s in SEEDS]
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        lines = sum(p.read_bytes().count(b"\n") for p in metrics if p.exists())
        if lines >= 3 * steps + 4:  # past every seed's first checkpoint, in the middle of episode 2
            break
        time.sleep(0.01)
    assert proc.poll() is None, proc.stderr.read().decode()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert all(Run(tmp_path / f"group-{s}").info["status"] == "running" for s in SEEDS)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    subprocess.run([sys.executable, "-m", "zrob_imrl.cli", "train", "--resume", str(tmp_path / "group-5"),
                    "--quiet"], check=True, env=env, capture_output=True)
    results = train_group([Seat(tmp_path / f"group-{s}") for s in (6, 7)])
    assert all(isinstance(r, Run) for r in results), results
    for s in SEEDS:
        assert _files(tmp_path / f"group-{s}") == _files(alone[s]), s


def test_ctrl_c_stops_every_seed_with_its_checkpoint_and_the_group_resumes(tmp_path):
    midi, episodes, steps = "triplets.mid", 3, 4
    alone = {s: _alone(tmp_path / f"alone-{s}", midi, _sets(s, episodes, steps)) for s in SEEDS}
    sets = [x for x in _sets(0, episodes, steps) if not x.startswith("seed=")]
    proc = subprocess.Popen([sys.executable, "-c", _GROUP, str(ROOT / "midi" / midi), str(tmp_path), *sets],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    metrics = [tmp_path / f"group-{s}" / "metrics.jsonl" for s in SEEDS]
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if sum(p.read_bytes().count(b"\n") for p in metrics if p.exists()) >= 3 * steps + 2:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    for s in SEEDS:
        assert f"resume with: zrob train --resume {tmp_path / f'group-{s}'}" in err
        assert Run(tmp_path / f"group-{s}").info["status"] == "interrupted"
    results = train_group([Seat(tmp_path / f"group-{s}") for s in SEEDS])
    assert all(isinstance(r, Run) for r in results), results
    for s in SEEDS:
        assert _files(tmp_path / f"group-{s}") == _files(alone[s]), s


def test_one_seed_computes_at_a_time_between_its_learners_calls(tmp_path, monkeypatch):
    """The seeds' threads take turns only where they wait for a batch: no seed's take
    (rig, microphone, onsets) starts while another's is under way.  Left to the GIL's
    switching (made frequent here), they interleaved inside their takes."""
    import threading

    from zrob_imrl.env import DrumEnv

    inside, most, guard = [0], [0], threading.Lock()
    step = DrumEnv.step

    def counted(self, *args, **kwargs):
        with guard:
            inside[0] += 1
            most[0] = max(most[0], inside[0])
        try:
            return step(self, *args, **kwargs)
        finally:
            with guard:
                inside[0] -= 1

    monkeypatch.setattr(DrumEnv, "step", counted)
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)
    try:
        results = train_group([Seat(tmp_path / f"s{s}", ROOT / "midi" / "straight_eighths.mid", None, _sets(s, 1, 4))
                               for s in SEEDS])
    finally:
        sys.setswitchinterval(old)
    assert all(isinstance(r, Run) for r in results), results
    assert most[0] == 1
