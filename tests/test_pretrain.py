"""zrob train --pretrain: a run that starts from another run's networks, or from a
simulator run of a config file; bad sources in one line; exact resume without the source."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from zrob_imrl.agent import DDPG, load_state
from zrob_imrl.cli import main
from zrob_imrl.pretrain import PretrainError
from zrob_imrl.train import Run, train

ROOT = Path(__file__).resolve().parent.parent
MIDI = ROOT / "midi" / "straight_eighths.mid"
OTHER = ROOT / "midi" / "triplets.mid"
NEW = dict(episodes=3, steps=4, seed=11)


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Run:
    """A finished run of 2 episodes of 4 takes: the networks to start from."""
    runs = tmp_path_factory.mktemp("src")
    return train(midi=MIDI, intrinsic=True, episodes=2, steps=4, seed=3, quiet=True,
                 overrides=[f"train.runs_dir={runs}", "train.record=false"])


def pretrained(runs: Path, src: Path, **kw) -> Run:
    return train(midi=MIDI, intrinsic=True, quiet=True, pretrain=src, overrides=[f"train.runs_dir={runs}"],
                 **{**NEW, **kw})


@pytest.fixture(scope="module")
def reference(tmp_path_factory, source) -> Run:
    """The uninterrupted pretrained run every interrupted one must reproduce."""
    return pretrained(tmp_path_factory.mktemp("ref"), source.path)


def test_the_new_run_starts_from_the_sources_networks_and_says_so(tmp_path, source):
    run = train(midi=MIDI, quiet=True, pretrain=source.path, episodes=1, steps=2, seed=11,
                overrides=[f"train.runs_dir={tmp_path}", "agent.noise=none"])
    policy = DDPG.load(source.path / "policy.pt")   # the source's final agent
    first = run.metrics()[0]
    # the first take is the source's final deterministic action on the same state (s_0 = 0)
    assert np.allclose(first["action"], policy.act(np.zeros(policy.obs_dim, np.float32), explore=False), atol=1e-6)
    assert np.allclose(run.info["start_action"], policy.start_action, atol=1e-6)
    fresh = train(midi=MIDI, quiet=True, episodes=1, steps=1, seed=11, overrides=[f"train.runs_dir={tmp_path}"])
    assert not np.allclose(fresh.info["start_action"], policy.start_action, atol=1e-3)  # not what seed 11 gives
    info = run.info
    src = info["pretrained_from"]
    assert src == {"path": str(source.path.resolve()), "run_id": source.path.name, "rig": "sim", "status": "done",
                   "episodes": 2, "takes": 8, "intrinsic": True, "replay_rows": 0}
    # the new run counts only its own takes
    assert info["steps_done"] == 2 and len(run.metrics()) == 2
    from zrob_imrl.data import read_takes

    assert [(t["episode"], t["step"], t["take"]) for t in read_takes(run.path).to_pylist()] == [(1, 1, 0), (1, 2, 1)]
    # the replay buffer did not come along: the checkpoint counts this run's 2 rows only
    assert load_state(run.path / "checkpoint.pt", "zrob-run")["replay_rows"] == 2


def test_the_internal_model_and_target_networks_are_the_sources_before_the_first_take(tmp_path, source):
    from zrob_imrl.config import load_config
    from zrob_imrl.pretrain import apply, from_run
    from zrob_imrl.train import Trainer, start_run

    cfg = load_config(None, [f"train.runs_dir={tmp_path}", "train.record=false", "seed=11"])
    src = from_run(source.path, MIDI, cfg)
    run = start_run(MIDI, cfg, intrinsic=True)
    trainer = Trainer(run, cfg, quiet=True)
    try:
        apply(trainer, src)
        for name in ("actor", "critic", "actor_target", "critic_target"):
            mine = getattr(trainer.agent, name).state_dict()
            assert all(torch.equal(mine[k], v) for k, v in src.state["agent"][name].items()), name
        model = trainer.curiosity.model.state_dict()
        assert all(torch.equal(model[k], v) for k, v in src.state["curiosity"]["model"].items())
        assert trainer.agent.steps == 0 and len(trainer.agent.buffer) == 0  # counts and buffer are its own
        assert trainer.agent.actor_opt.param_groups[0]["lr"] == cfg.agent.actor_lr
    finally:
        trainer.close()


def test_the_replay_buffer_comes_along_when_asked_and_resume_needs_no_source(tmp_path, source):
    src = tmp_path / "source"
    shutil.copytree(source.path, src)
    kw = dict(midi=MIDI, quiet=True, pretrain=src, pretrain_buffer=True, steps=3, seed=11)
    whole = train(episodes=2, overrides=[f"train.runs_dir={tmp_path / 'a'}"], **kw)
    part = train(episodes=1, overrides=[f"train.runs_dir={tmp_path / 'b'}"], **kw)
    assert part.info["pretrained_from"]["replay_rows"] == 8 and part.info["steps_done"] == 3
    width = 4 * (2 * DDPG.load(source.path / "policy.pt").obs_dim + 4 + 2)
    # the source's 8 rows are the new run's first transitions, its own 3 takes follow
    assert (part.path / "replay.bin").read_bytes()[:8 * width] == (source.path / "replay.bin").read_bytes()[:8 * width]
    assert load_state(part.path / "checkpoint.pt", "zrob-run")["replay_rows"] == 11
    shutil.rmtree(src)
    resumed = train(resume=part.path, episodes=2, quiet=True)
    assert resumed.metrics() == whole.metrics()
    assert len(whole.metrics()) == 6  # its own takes only


def test_a_config_source_is_first_trained_on_the_simulator(tmp_path, capsys):
    fitted = tmp_path / "fitted.yaml"
    fitted.write_text("arms:\n  - name: right\n    physics:\n      k: 11.5\n")
    runs = tmp_path / "runs"
    code = main(["train", "--midi", str(MIDI), "--config", str(ROOT / "configs" / "standin.yaml"),
                 "--set", "standin.sound=", "--episodes", "1", "--steps", "2", "--runs-dir", str(runs),
                 "--pretrain", str(fitted), "--pretrain-episodes", "1", "--quiet"])
    out = capsys.readouterr().out
    assert code == 0
    (pre,) = runs.glob("*-pretrain")
    assert f"pretrained from: {pre.resolve()} (2 takes on rig sim)" in out
    (new,) = [p for p in runs.iterdir() if p != pre]
    sim = Run(pre).cfg
    assert sim.rig == "sim" and sim.arm("right").physics.k == 11.5 and not sim.train.record
    assert sim.train.episodes == 1 and Run(pre).info["status"] == "done"
    info = Run(new).info
    assert Run(new).cfg.rig == "standin"
    assert info["pretrained_from"]["path"] == str(pre.resolve())
    assert info["pretrained_from"]["config"] == str(fitted.resolve())
    assert info["pretrained_from"]["takes"] == 2 and info["steps_done"] == 2


def test_pretraining_on_the_fitted_simulator_reads_no_hidden_value(tmp_path):
    """The simulator run a stand-in's fitted overlay pretrains on is built without
    ``zrob_imrl.standin``, which alone draws the hidden values: importing it fails there."""
    fitted = tmp_path / "fitted.yaml"
    fitted.write_text("arms:\n  - name: right\n    physics:\n      k: 11.5\n")
    code = f"""
import sys
sys.modules["zrob_imrl.standin"] = None      # any import of it now fails
from pathlib import Path
from zrob_imrl.config import load_config
from zrob_imrl.pretrain import from_config
cfg = load_config({str(ROOT / "configs" / "standin.yaml")!r}, ["standin.sound=", "train.steps=2",
                  "train.runs_dir={tmp_path / 'runs'}"])
assert cfg.rig == "standin"
source = from_config({str(fitted)!r}, Path({str(MIDI)!r}), cfg, 1, True)
print(source.record["takes"])
"""
    out = subprocess.run([sys.executable, "-c", code], check=True, timeout=600, capture_output=True, text=True)
    assert out.stdout.split()[-1] == "2"
    (pre,) = (tmp_path / "runs").glob("*-pretrain")
    assert Run(pre).cfg.rig == "sim" and Run(pre).cfg.arm("right").physics.k == 11.5


def _dirs(path: Path) -> list[Path]:
    return sorted(path.iterdir()) if path.exists() else []


@pytest.mark.parametrize("case", ["missing", "shape", "pattern", "arms", "empty", "with-resume"])
def test_a_bad_source_is_one_line_exit_2_and_nothing_written(tmp_path, source, capsys, case):
    runs = tmp_path / "runs"
    args = ["train", "--midi", str(MIDI), "--episodes", "1", "--steps", "2", "--runs-dir", str(runs), "--quiet",
            "--pretrain", str(source.path)]
    expect = {"missing": "not found", "shape": "actor layers [150, 100], the new run's config [16]",
              "pattern": "learned another pattern", "arms": "drives the arms",
              "empty": "not a zrob run directory", "with-resume": "drop --pretrain"}[case]
    if case == "missing":
        args[-1] = str(tmp_path / "nowhere")
    elif case == "shape":
        args += ["--set", "agent.actor_hidden=[16]"]
    elif case == "pattern":
        args[2] = str(OTHER)
    elif case == "arms":
        cfg = tmp_path / "other_arms.yaml"  # as many arms (the same shapes), other names
        cfg.write_text(yaml.safe_dump({"arms": [{"name": "east"}, {"name": "west"}],
                                       "pattern": {"note_map": {38: "east", 40: "west"}}}))
        args += ["--config", str(cfg)]
    elif case == "empty":
        (tmp_path / "empty").mkdir()
        args[-1] = str(tmp_path / "empty")
    elif case == "with-resume":
        args = ["train", "--resume", str(source.path), "--pretrain", str(source.path)]
    before = sorted(p.name for p in source.path.iterdir())
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("zrob train: error:") and expect in err[0], err
    assert _dirs(runs) == []  # nothing written
    assert sorted(p.name for p in source.path.iterdir()) == before


def test_a_source_in_training_is_refused(tmp_path, source):
    from zrob_imrl.train import RunBusyError, RunLock

    with RunLock(source.path):
        with pytest.raises(RunBusyError):
            pretrained(tmp_path, source.path)
    assert _dirs(tmp_path) == []


def test_pretrain_episodes_only_with_a_config_source(tmp_path, source):
    with pytest.raises(PretrainError, match="CONFIG"):
        pretrained(tmp_path, source.path, pretrain_episodes=3)
    assert _dirs(tmp_path) == []


def _wait_lines(runs: Path, n: int, proc: subprocess.Popen, timeout: float = 120.0) -> Path:
    import time

    t = time.time()
    while time.time() - t < timeout:
        ended = proc.poll() is not None
        dirs = list(runs.glob("*"))
        if dirs and (dirs[0] / "metrics.jsonl").exists():
            if (dirs[0] / "metrics.jsonl").read_bytes().count(b"\n") >= n:
                return dirs[0]
        if ended:
            pytest.fail(f"training ended early: {proc.stderr.read().decode()}")
        time.sleep(0.005)
    pytest.fail("training did not progress")


def test_sigkill_then_resume_is_identical_and_does_not_read_the_source(tmp_path, source, reference):
    src = tmp_path / "source"
    shutil.copytree(source.path, src)
    runs = tmp_path / "runs"
    code = (f"from zrob_imrl.train import train; train(midi={str(MIDI)!r}, intrinsic=True, quiet=True, "
            f"pretrain={str(src)!r}, overrides=['train.runs_dir={runs}'], episodes={NEW['episodes']}, "
            f"steps={NEW['steps']}, seed={NEW['seed']})")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    path = _wait_lines(runs, 6, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert Run(path).info["status"] != "done"
    shutil.rmtree(src)  # the resumed run needs nothing of its source
    resumed = train(resume=path, quiet=True)
    assert resumed.metrics() == reference.metrics()
    assert resumed.info["status"] == "done"
    assert resumed.info["pretrained_from"]["path"] == str(src.resolve())  # recorded, not read again
