"""Algorithm 1 end to end on the simulated rig: run directories, resume after SIGKILL, Ctrl-C."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from zrob_imrl.errors import DriverError
from zrob_imrl.trajectory import Stroke, make_plan
from zrob_imrl.train import Run, RunError, train

ROOT = Path(__file__).resolve().parent.parent
MIDI = ROOT / "midi" / "straight_eighths.mid"
ARGS = dict(episodes=3, steps=4, seed=7)
ZROB = [shutil.which("zrob")] if shutil.which("zrob") else [sys.executable, "-m", "zrob_imrl"]


def run_train(runs: Path, **kw) -> Run:
    return train(midi=MIDI, intrinsic=True, quiet=True, overrides=[f"train.runs_dir={runs}"], **{**ARGS, **kw})


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> list[dict]:
    """The uninterrupted run every interrupted one must reproduce."""
    return run_train(tmp_path_factory.mktemp("ref")).metrics()


def test_run_directory_holds_everything(tmp_path, reference):
    run = run_train(tmp_path)
    for name in ("config.yaml", "pattern.mid", "metrics.jsonl", "checkpoint.pt", "policy.pt", "best.json", "run.json"):
        assert (run.path / name).exists(), name
    assert run.path.name.endswith("-straight_eighths-int")
    assert run.cfg.train.episodes == 3 and run.cfg.seed == 7 and run.cfg.train.intrinsic
    assert (run.path / "pattern.mid").read_bytes() == MIDI.read_bytes()
    m = run.metrics()
    # counted from 1, as the progress bar and the audio file names count
    assert [(x["episode"], x["step"]) for x in m] == [(e, s) for e in range(1, 4) for s in range(1, 5)]
    for key in ("action", "params", "r_ext", "r_int", "r", "onsets", "timing_error_ms", "extra", "missed"):
        assert key in m[0]
    assert all(x["r"] == pytest.approx(x["r_ext"] + x["r_int"]) for x in m)  # beta = 1
    best = run.best
    assert best["r_ext"] == max(x["r_ext"] for x in m)
    (row,) = [x for x in m if (x["episode"], x["step"]) == (best["episode"], best["step"])]
    assert row["r_ext"] == best["r_ext"] and row["action"] == best["action"]
    assert run.info["status"] == "done" and run.info["steps_done"] == 12
    assert m == reference  # a fixed seed reproduces a run exactly


def test_extrinsic_only_ignores_the_intrinsic_reward(tmp_path):
    run = train(midi=MIDI, quiet=True, overrides=[f"train.runs_dir={tmp_path}"], episodes=1, steps=3, seed=7)
    assert run.path.name.endswith("-ext")
    assert all(x["r"] == x["r_ext"] for x in run.metrics())


def _spawn(runs: Path) -> subprocess.Popen:
    code = (f"from zrob_imrl.train import train; train(midi={str(MIDI)!r}, intrinsic=True, quiet=True, "
            f"overrides=['train.runs_dir={runs}'], episodes={ARGS['episodes']}, steps={ARGS['steps']}, seed={ARGS['seed']})")
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_lines(runs: Path, n: int, proc: subprocess.Popen, timeout: float = 120.0) -> Path:
    t = time.time()
    while time.time() - t < timeout:
        ended = proc.poll() is not None  # looked at before the lines: a run may finish in between
        dirs = list(runs.glob("*"))
        if dirs and (dirs[0] / "metrics.jsonl").exists():
            if (dirs[0] / "metrics.jsonl").read_bytes().count(b"\n") >= n:
                return dirs[0]
        if ended:
            err = proc.stderr.read()
            pytest.fail(f"training ended early: {err.decode() if isinstance(err, bytes) else err}")
        time.sleep(0.005)
    pytest.fail("training did not progress")


@pytest.mark.parametrize("kill_after", [1, 5, 10])
def test_sigkill_then_resume_gives_the_same_metrics(tmp_path, reference, kill_after):
    proc = _spawn(tmp_path)
    path = _wait_lines(tmp_path, kill_after, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert Run(path).info["status"] != "done"
    from zrob_imrl.data import read_takes

    # every take the last checkpoint covers reads back (later ones, if their write finished)
    killed = read_takes(path).to_pylist() if (path / "takes").exists() else []
    logged = Run(path).metrics()
    assert [(t["episode"], t["step"]) for t in killed] == [(x["episode"], x["step"]) for x in logged[:len(killed)]]
    assert len(killed) >= 4 * (kill_after // 4)     # at least the takes the last checkpoint covers
    resumed = train(resume=path, quiet=True)
    assert resumed.metrics() == reference
    assert resumed.info["status"] == "done"
    takes = read_takes(path).to_pylist()           # after resume: each take once, as logged
    assert [(t["episode"], t["step"], t["r_ext"]) for t in takes] == [
        (x["episode"], x["step"], x["r_ext"]) for x in reference]


def test_ctrl_c_checkpoints_and_says_how_to_resume(tmp_path, reference):
    proc = subprocess.Popen([*ZROB, "train", "--midi", str(MIDI), "--intrinsic", "--episodes", "3", "--steps", "4",
                             "--seed", "7", "--runs-dir", str(tmp_path), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    path = _wait_lines(tmp_path, 6, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert f"resume with: zrob train --resume {path}" in err and "Traceback" not in err
    assert Run(path).info["status"] == "interrupted"
    out = subprocess.run([*ZROB, "train", "--resume", str(path), "--quiet"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert f"play it: zrob play --run {path}" in out.stdout
    assert Run(path).metrics() == reference


def test_a_rig_fault_keeps_the_checkpoint_and_the_run_resumable(tmp_path, reference, monkeypatch):
    from zrob_imrl.rig import SimRig

    real = SimRig.perform

    def failing(self, plan):
        if self.takes == 6:
            raise DriverError("right motor: no reply within 20 ms (test fault)")
        return real(self, plan)

    monkeypatch.setattr(SimRig, "perform", failing)
    with pytest.raises(DriverError, match="no reply"):
        run_train(tmp_path)
    (path,) = tmp_path.glob("*")
    assert Run(path).info["status"] == "failed"
    monkeypatch.setattr(SimRig, "perform", real)
    assert train(resume=path, quiet=True).metrics() == reference


def test_bad_requests(tmp_path):
    with pytest.raises(RunError, match="not found"):
        train(resume=tmp_path / "nope", quiet=True)
    (tmp_path / "empty").mkdir()
    with pytest.raises(RunError, match="not a zrob run directory"):
        train(resume=tmp_path / "empty", quiet=True)
    done = train(midi=MIDI, quiet=True, overrides=[f"train.runs_dir={tmp_path}"], episodes=1, steps=1)
    with pytest.raises(RunError, match="already complete"):
        train(resume=done.path, quiet=True)
    assert not list((tmp_path / "runs").glob("*")) if (tmp_path / "runs").exists() else True


def test_progress_bar_unless_quiet(tmp_path):
    args = [*ZROB, "train", "--midi", str(MIDI), "--episodes", "2", "--steps", "2", "--runs-dir", str(tmp_path)]
    loud = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert loud.returncode == 0, loud.stderr
    assert "episode 2/2" in loud.stderr and "4/4" in loud.stderr and "r_ext=" in loud.stderr
    quiet = subprocess.run([*args, "--quiet"], capture_output=True, text=True, timeout=120)
    assert quiet.returncode == 0 and quiet.stderr == ""
    assert "run: " in quiet.stdout and "play it: zrob play --run" in quiet.stdout



def test_needs_compile_until_the_cache_holds_the_simulator(tmp_path):
    """numba compiles the simulator once per install (cache=True), not once per process."""
    import os

    from zrob_imrl.rig import SimRig
    from zrob_imrl.sim.arm import needs_compile

    check = [sys.executable, "-c", "from zrob_imrl.sim.arm import needs_compile; print(needs_compile())"]
    empty = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}  # a fresh install's cache
    assert subprocess.run(check, env=empty, capture_output=True, text=True).stdout.strip() == "True"
    rig = SimRig()
    rig.perform(make_plan(0.5, ["right"], [Stroke("right", 0.2, 8.0, 0.6, 0.26)]))  # compiles or loads
    assert not needs_compile()
    assert subprocess.run(check, capture_output=True, text=True).stdout.strip() == "False"  # a new process


def test_the_compile_is_announced_before_the_bar_and_changes_no_take(tmp_path, reference, monkeypatch, capsys):
    """A cold start (a fresh install's full compile takes 20-60 s, too long for a test, so
    needs_compile says so here) is announced, done with a take of its own before the
    progress bar starts, and leaves the run's takes as they are."""
    import zrob_imrl.sim.arm as arm

    monkeypatch.setattr(arm, "needs_compile", lambda: True)
    run = train(midi=MIDI, intrinsic=True, overrides=[f"train.runs_dir={tmp_path}"], **ARGS)
    err = capsys.readouterr().err
    assert err.startswith("compiling the simulator, once per install (about 30 s)\n")
    assert "episode 3/3" in err and "r(mean 4)=" in err
    assert run.metrics() == reference


def _wait_locked(runs: Path, proc: subprocess.Popen, timeout: float = 120.0) -> Path:
    """The run directory once ``proc`` holds its lock and has written its first checkpoint."""
    t = time.time()
    while time.time() - t < timeout:
        for d in runs.glob("*"):
            lock = d / "lock"
            if lock.exists() and lock.read_text().strip() == str(proc.pid) and (d / "checkpoint.pt").exists():
                return d
        if proc.poll() is not None:
            pytest.fail(f"training ended early: {proc.stderr.read().decode()}")
        time.sleep(0.01)
    pytest.fail("training did not take the lock")


def test_one_trainer_per_run_and_a_killed_ones_lock_is_taken_over(tmp_path, reference):
    proc = subprocess.Popen([*ZROB, "train", "--midi", str(MIDI), "--intrinsic", "--episodes", "3", "--steps", "4",
                             "--seed", "7", "--runs-dir", str(tmp_path), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        path = _wait_locked(tmp_path, proc)
        proc.send_signal(signal.SIGSTOP)  # holds the lock, and cannot finish while the second one tries
        second = subprocess.run([*ZROB, "train", "--resume", str(path), "--quiet"], capture_output=True, text=True,
                                timeout=120)
        assert second.returncode == 2
        assert second.stderr.count("\n") == 1 and "Traceback" not in second.stderr
        assert f"zrob train: error: run '{path}' is in use by process {proc.pid}" in second.stderr
    finally:
        proc.kill()  # SIGKILL: no chance to release the lock
        proc.wait()
    assert (path / "lock").read_text().strip() == str(proc.pid)  # a stale lock file, no lock
    resumed = subprocess.run([*ZROB, "train", "--resume", str(path), "--quiet"], capture_output=True, text=True,
                             timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    m = Run(path).metrics()
    assert [(x["episode"], x["step"]) for x in m] == [(e, s) for e in range(1, 4) for s in range(1, 5)]  # no duplicates
    assert m == reference
    assert (path / "lock").read_text() == ""  # released at the end


def test_resume_with_more_episodes_extends_a_finished_run(tmp_path, reference, capsys):
    short = run_train(tmp_path, episodes=1)
    assert short.info["status"] == "done" and len(short.metrics()) == 4
    run = train(resume=short.path, episodes=3)
    err = capsys.readouterr().err
    assert f"extending run {short.path} from 1 to 3 episodes" in err
    assert run.metrics() == reference  # the same as an uninterrupted run of 3 episodes
    assert run.cfg.train.episodes == 3
    info = run.info
    assert (info["episodes"], info["steps_total"], info["steps_done"], info["status"]) == (3, 12, 12, "done")
    assert run.best["r_ext"] == max(x["r_ext"] for x in reference)


def test_resume_refuses_to_cut_a_run_or_change_its_steps(tmp_path, capsys):
    from zrob_imrl.cli import main

    run = run_train(tmp_path, episodes=2, steps=2)
    before = {str(p): p.read_bytes() for p in run.path.rglob("*") if p.is_file()}
    for args, words in ((["--episodes", "1"], "has done 2 episodes; it cannot be cut to 1 (give at least 2)"),
                        (["--episodes", "2"], "is already complete (2 episodes); --episodes N with N > 2 extends it"),
                        ([], "is already complete"),
                        (["--steps", "3"], "--steps cannot change with --resume"),
                        (["--episodes", "3", "--seed", "1"], "drop --seed")):
        code = main(["train", "--resume", str(run.path), "--quiet", *args])
        out = capsys.readouterr()
        assert code == 2, out.err
        assert out.err.count("\n") == 1 and words in out.err and out.out == ""
    assert {str(p): p.read_bytes() for p in run.path.rglob("*") if p.is_file()} == before
    with pytest.raises(RunError, match="only episodes=N may change"):
        train(resume=run.path, steps=3)


def _interrupt_in_take(monkeypatch, take: int, hard: bool) -> None:
    """Ctrl-C during take ``take``: the first one (SIGINT, the take finishes) or a second (at once)."""
    from zrob_imrl.rig import SimRig

    real = SimRig.perform

    def perform(self, plan):
        if self.takes == take:
            if hard:
                raise KeyboardInterrupt
            signal.raise_signal(signal.SIGINT)
        return real(self, plan)

    monkeypatch.setattr(SimRig, "perform", perform)


def test_a_second_ctrl_c_inside_a_take_keeps_the_last_consistent_checkpoint(tmp_path, reference, monkeypatch):
    _interrupt_in_take(monkeypatch, 6, hard=True)
    with pytest.raises(KeyboardInterrupt):
        run_train(tmp_path)
    monkeypatch.undo()
    (path,) = tmp_path.glob("*")
    assert Run(path).info["status"] == "interrupted"
    assert train(resume=path, quiet=True).metrics() == reference


def test_a_run_stopped_mid_episode_can_be_shortened_to_the_episode_it_started(tmp_path, reference, monkeypatch):
    _interrupt_in_take(monkeypatch, 6, hard=False)
    with pytest.raises(KeyboardInterrupt):
        run_train(tmp_path)
    monkeypatch.undo()
    (path,) = tmp_path.glob("*")
    with pytest.raises(RunError, match="has done 1 episode and started episode 2; it cannot be cut to 1 "
                                       r"\(give at least 2\)"):
        train(resume=path, episodes=1, quiet=True)
    run = train(resume=path, episodes=2, quiet=True)
    assert run.metrics() == reference[:8] and run.info["status"] == "done" and run.cfg.train.episodes == 2


def _writer_children() -> list[int]:
    """PIDs of this process's live children that run the take recorder's writer."""
    import os

    found = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()
            cmd = Path(f"/proc/{d}/cmdline").read_bytes()
        except OSError:
            continue
        if int(stat[1]) == os.getpid() and stat[0] != "Z" and b"_writer_main" in cmd:
            found.append(int(d))
    return found


def test_a_resume_refused_after_the_recorder_started_leaves_no_writer_process(tmp_path):
    run = train(midi=MIDI, quiet=True, overrides=[f"train.runs_dir={tmp_path}"], episodes=2, steps=2, seed=3)
    assert run.cfg.train.record and (run.path / "takes").is_dir()     # the default: every take recorded
    assert _writer_children() == []
    with pytest.raises(RunError, match="cannot be cut to 1"):
        train(resume=run.path, episodes=1, quiet=True)          # refused in load_checkpoint, after the
    assert _writer_children() == []                              # recorder's writer had started


def test_a_run_records_its_onset_model_and_resume_refuses_another(tmp_path, capsys):
    """run.json names the onset model and its SHA-256; a resume whose model file has changed
    since (a drum calibrated again) is refused in one line and touches nothing: its rewards
    would come from another detector."""
    import hashlib
    import shutil as sh

    import numpy as np

    from zrob_imrl.audio.onset_model import MODEL_FILE, OnsetModel, default_model
    from zrob_imrl.cli import main

    import zrob_imrl.audio

    shipped = Path(zrob_imrl.audio.__file__).parent / MODEL_FILE
    run = run_train(tmp_path / "a", episodes=1, steps=2)
    assert run.info["onset_model"] == {"file": "", "sha256": hashlib.sha256(shipped.read_bytes()).hexdigest()}
    rules = train(midi=MIDI, intrinsic=True, quiet=True, episodes=1, steps=2,
                  overrides=[f"train.runs_dir={tmp_path / 'r'}", "onsets.method=rules"])
    assert "onset_model" not in rules.info                     # the rules detector uses no model

    model = tmp_path / "rig.onsets.npz"
    sh.copyfile(shipped, model)
    run = train(midi=MIDI, intrinsic=True, quiet=True, episodes=1, steps=2,
                overrides=[f"train.runs_dir={tmp_path / 'b'}", f"onsets.model={model}"])
    assert run.info["onset_model"]["file"] == str(model)
    code = main(["train", "--resume", str(run.path), "--episodes", "2", "--quiet"])
    assert code == 0, capsys.readouterr().err                  # the same file: resumed
    w = dict(default_model().weights)
    w["f2_bias"] = w["f2_bias"] + np.float32(0.5)
    OnsetModel(w).save(model)                                  # calibrated again
    before = {str(p): p.read_bytes() for p in run.path.rglob("*") if p.is_file()}
    code = main(["train", "--resume", str(run.path), "--episodes", "3", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "another detector" in err and "rig.onsets.npz" in err
    assert {str(p): p.read_bytes() for p in run.path.rglob("*") if p.is_file()} == before


def test_a_run_made_with_an_older_shipped_model_resumes_with_it(tmp_path):
    """A run made before the shipped model changed says ``onsets.model: ""`` in its config and
    records the older model's SHA-256 in run.json (as the kept runs of results/intrinsic-fresh
    do).  It is read as that model by its name (``shipped:1``), so it resumes, and its resumed
    episodes are exactly those of a run trained straight through with that model."""
    import json

    import yaml

    from zrob_imrl.audio.onset_model import model_digest

    assert model_digest("shipped:1") != model_digest("")      # the newest is another model
    pinned = ["onsets.model=shipped:1"]
    straight = train(midi=MIDI, intrinsic=True, quiet=True, episodes=2, steps=3, seed=3,
                     overrides=[f"train.runs_dir={tmp_path / 's'}", *pinned])
    run = train(midi=MIDI, intrinsic=True, quiet=True, episodes=1, steps=3, seed=3,
                overrides=[f"train.runs_dir={tmp_path / 'r'}", *pinned])
    # what such a run held before the change: "" for the shipped model, the older one's digest
    cfg = yaml.safe_load((run.path / "config.yaml").read_text())
    cfg["onsets"]["model"] = ""
    (run.path / "config.yaml").write_text(yaml.safe_dump(cfg))
    info = json.loads((run.path / "run.json").read_text())
    info["onset_model"] = {"file": "", "sha256": model_digest("shipped:1")}
    (run.path / "run.json").write_text(json.dumps(info))
    assert Run(run.path).cfg.onsets.model == "shipped:1"
    resumed = train(resume=run.path, episodes=2, quiet=True)
    assert resumed.metrics() == straight.metrics()
    # a run made with the newest model keeps reading "" as the newest
    new = train(midi=MIDI, intrinsic=True, quiet=True, episodes=1, steps=2,
                overrides=[f"train.runs_dir={tmp_path / 'n'}"])
    assert new.cfg.onsets.model == "" and new.info["onset_model"]["sha256"] == model_digest("")
