"""Recorded takes: Parquet rows and FLAC audio that survive a SIGKILL, read back as written."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

from zrob_imrl.data import (  # noqa: E402
    INTERRUPTED, PART, PENDING, TAKES, DataError, TakeRecorder, read_takes, read_telemetry, set_aside_after,
    take_name,
)

ARMS = ("right", "left")


def row(episode: int, step: int, take: int) -> dict:
    return {"episode": episode, "step": step, "take": take, "rig": "sim", "action": [0.1, -0.2, 0.3, -0.4],
            "f_right": 8.0 + step, "A_right": 0.5, "B_right": 0.26, "f_left": 7.0, "A_left": 0.6, "B_left": 0.26,
            "strokes": [{"arm": "right", "time": 0.0, "f": 8.0, "A": 0.5, "B": 0.26, "velocity": 90}],
            "onset_times": [0.001 * take, 0.125], "onset_strengths": [0.5, 0.25],
            "r_ext": -0.1 * take, "r_int": 0.01, "r": -0.1 * take + 0.01, "extra": 0, "missed": 1,
            "timing_error_ms": 1.5, "latency": 0.004, "t0": -0.3, "sr": 8000, "retakes": 0,
            "hit_times": [0.002], "hit_arms": ["right"]}


def test_rows_audio_and_telemetry_read_back_as_written(tmp_path):
    rec = TakeRecorder(tmp_path, ARMS)
    audio = (np.sin(np.arange(8000) / 10.0) * 0.5).astype(np.float32)
    tel = {"t": np.linspace(0, 1, 5), "arms": {a: {"command": np.arange(5.0), "angle": np.arange(5.0) + 0.1,
                                                   "velocity": np.zeros(5), "current": np.ones(5),
                                                   "temperature": np.full(5, 30.0)} for a in ARMS}}
    k = 0
    for ep in (1, 2):
        for st in (1, 2, 3):
            rec.add(row(ep, st, k), audio * (k + 1) / 7, 8000, -0.3, telemetry=tel)
            k += 1
        rec.end_episode(ep)
    rec.add(row(3, 1, k), audio, 8000, -0.3)   # the episode in progress
    rec.flush()
    rec.close()

    t = read_takes(tmp_path).to_pandas()
    assert list(zip(t.episode, t.step)) == [(1, 1), (1, 2), (1, 3), (2, 1), (2, 2), (2, 3), (3, 1)]
    assert t.r_ext.tolist() == pytest.approx([-0.1 * i for i in range(7)])
    assert t.onset_times[4].tolist() == pytest.approx([0.004, 0.125])
    assert t.strokes[0][0]["velocity"] == 90 and t.f_right.tolist()[:3] == [9.0, 10.0, 11.0]
    assert len(read_takes(tmp_path, pending=False)) == 6          # finished episodes only
    import soundfile as sf

    back, sr = sf.read(tmp_path / t.audio[4], dtype="float32")
    assert sr == 8000 and np.allclose(back, audio * 5 / 7, atol=1e-4)  # FLAC, 16 bit
    from zrob_imrl.audio.capture import audio_t0

    assert audio_t0(tmp_path / t.audio[4]) == pytest.approx(-0.3)      # its pattern time inside
    assert sorted(p.name for p in (tmp_path / TAKES).iterdir()) == [PENDING, "e0001.parquet", "e0002.parquet"]
    # plain pyarrow (and so pandas, polars, DuckDB) reads the directory: the pending dir is skipped
    import pyarrow.dataset as ds

    assert ds.dataset(tmp_path / TAKES, format="parquet").count_rows() == 6
    tel_t = read_telemetry(tmp_path).to_pandas()
    assert len(tel_t) == 6 * 2 * 5 and set(tel_t.arm) == set(ARMS)
    assert tel_t[(tel_t.episode == 2) & (tel_t.arm == "left")].angle.tolist() == pytest.approx(
        [0.1, 1.1, 2.1, 3.1, 4.1] * 3)


def test_a_failed_write_is_reported_to_the_loop(tmp_path):
    rec = TakeRecorder(tmp_path, ARMS)
    bad = row(1, 1, 0)
    bad["r_ext"] = "not a number"
    rec.add(bad)
    with pytest.raises(DataError, match="recording a take failed"):
        rec.flush()
    rec.close()


def test_resume_sets_the_takes_after_the_checkpoint_aside(tmp_path):
    rec = TakeRecorder(tmp_path, ARMS, audio=False)
    for st in (1, 2):
        rec.add(row(1, st, st))
    rec.end_episode(1)
    for st in (1, 2):
        rec.add(row(2, st, 10 + st))
    rec.flush()
    rec.close()
    # the run's checkpoint is at the start of episode 2: its takes are redone after resume
    assert set_aside_after(tmp_path, 2) == 2
    assert len(read_takes(tmp_path)) == 2
    assert sorted(p.name for p in (tmp_path / TAKES / INTERRUPTED).iterdir()) == [
        take_name(2, 1) + PART, take_name(2, 2) + PART]


def test_a_run_cut_short_before_the_pending_files_were_arrow_resumes(tmp_path):
    """Runs recorded before kept their episode in progress as one-row Parquet files: a
    resume reads, sets aside and merges them beside the new Arrow ones."""
    rec = TakeRecorder(tmp_path, ARMS, audio=False)
    for st in (1, 2, 3):
        rec.add(row(1, st, st))
    rec.flush()
    rec.close()
    pending = tmp_path / TAKES / PENDING
    old = pending / (take_name(1, 2) + ".parquet")
    with pa.memory_map(str(pending / (take_name(1, 2) + PART))) as f:
        pq.write_table(pa.ipc.open_file(f).read_all(), old)   # as the old writer wrote it
    (pending / (take_name(1, 2) + PART)).unlink()
    assert read_takes(tmp_path).column("take").to_pylist() == [1, 2, 3]
    # the checkpoint came after step 2 of episode 1: step 3 is redone; a later episode's
    # resume merges what is left
    assert set_aside_after(tmp_path, 1, step=2) == 1
    assert set_aside_after(tmp_path, 2) == 0
    assert sorted(p.name for p in (tmp_path / TAKES).glob("*.parquet")) == ["e0001.parquet"]
    assert read_takes(tmp_path, pending=False).column("take").to_pylist() == [1, 2]


def test_an_unreadable_pending_take_is_named_and_kept(tmp_path):
    """A pending file that does not read (a disk fault; the writer itself never leaves
    one half-written) stops the resume's merge with a DataError naming it, and nothing
    of the episode is dropped."""
    rec = TakeRecorder(tmp_path, ARMS, audio=False)
    for st in (1, 2):
        rec.add(row(1, st, st))
    rec.flush()
    rec.close()
    bad = tmp_path / TAKES / PENDING / (take_name(1, 2) + PART)
    bad.write_bytes(bad.read_bytes()[:40])
    for call in (lambda: set_aside_after(tmp_path, 2), lambda: read_takes(tmp_path)):
        with pytest.raises(DataError, match=f"cannot read .*{bad.name}"):
            call()
    assert sorted(p.name for p in (tmp_path / TAKES / PENDING).iterdir()) == [
        take_name(1, 1) + PART, take_name(1, 2) + PART]
    assert not (tmp_path / TAKES / "e0001.parquet").exists()


def test_a_run_without_takes_says_so(tmp_path):
    with pytest.raises(DataError, match="has no recorded takes"):
        read_takes(tmp_path)


@pytest.mark.parametrize("delay", [0.3, 0.9])
def test_sigkill_mid_write_leaves_every_earlier_take_readable(tmp_path, delay):
    """A writer killed at an arbitrary moment (mid-file, mid-compaction): every take whose
    file was completed reads back whole, and nothing half-written looks like a take."""
    code = textwrap.dedent(f"""
        import sys, numpy as np
        sys.path.insert(0, {str(os.path.dirname(__file__))!r})
        from test_data import row
        from zrob_imrl.data import TakeRecorder
        rec = TakeRecorder({str(tmp_path)!r}, ("right", "left"))
        audio = np.zeros(44100, np.float32)
        k = 0
        for ep in range(1, 1000):
            for st in range(1, 6):
                rec.add(row(ep, st, k), audio, 44100, -0.3)
                k += 1
                rec.flush()
                print(k, flush=True)
            rec.end_episode(ep)
    """)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    done = 0
    try:
        while done < 7:   # wait for real progress, then kill after a further delay
            line = p.stdout.readline()
            assert line, "the writer stopped early"
            done = int(line)
        import time

        time.sleep(delay)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    t = read_takes(tmp_path).to_pandas()
    assert len(t) >= done
    assert list(t["take"]) == list(range(len(t)))               # a prefix, no gap, no duplicate
    assert t.r_ext.tolist() == pytest.approx([-0.1 * i for i in range(len(t))])


# -------------------------------------------------------- recorded by training, rescored


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    from zrob_imrl.train import train

    root = tmp_path_factory.mktemp("rec")
    midi = os.path.join(os.path.dirname(__file__), "..", "midi", "triplets.mid")
    return train(midi=midi, intrinsic=True, episodes=2, steps=3, seed=2, quiet=True,
                 overrides=[f"train.runs_dir={root}"])


def test_training_records_every_take_as_logged(recorded_run):
    run = recorded_run
    t = read_takes(run.path).to_pylist()
    m = run.metrics()
    assert [(r["episode"], r["step"]) for r in t] == [(x["episode"], x["step"]) for x in m]
    for r, x in zip(t, m):
        assert r["r_ext"] == pytest.approx(x["r_ext"]) and r["r_int"] == pytest.approx(x["r_int"])
        assert r["action"] == pytest.approx(x["action"]) and len(r["onset_times"]) == x["onsets"]
        assert r["f_right"] == pytest.approx(x["params"]["right"]["f"])
        assert r["retakes"] == 0 and r["rig"] == "sim" and r["hit_times"]   # the simulator's own hits
        assert len(r["strokes"]) == 6 and (run.path / r["audio"]).is_file()
    assert len(read_telemetry(run.path)) == 0                                # no hardware telemetry


def test_rescore_with_the_same_config_reproduces_the_takes(recorded_run, capsys):
    from zrob_imrl import cli

    capsys.readouterr()
    assert cli.main(["rescore", str(recorded_run.path), "--name", "same", "--json"]) == 0
    doc = __import__("json").loads(capsys.readouterr().out)
    assert doc["takes"] == 6 and doc["added"] == doc["removed"] == 0
    new = pq.read_table(recorded_run.path / "rescored" / "same.parquet").to_pylist()
    for r, x in zip(new, recorded_run.metrics()):
        assert r["r_ext"] == pytest.approx(x["r_ext"], abs=1e-4)   # the FLAC holds 24-bit samples
        assert r["r_int"] == pytest.approx(x["r_int"], rel=1e-3, abs=1e-6)  # Algorithm 2 replayed
    assert len(read_takes(recorded_run.path)) == 6                    # the old table is untouched


def test_rescore_with_another_detector_reports_what_changed(recorded_run, capsys):
    from zrob_imrl import cli

    capsys.readouterr()
    assert cli.main(["rescore", str(recorded_run.path), "--name", "rules", "--set", "onsets.method=rules"]) == 0
    out = capsys.readouterr().out
    assert "6 takes rescored" in out and "episode" in out and "rescored/rules.parquet" in out
    assert cli.main(["rescore", str(recorded_run.path), "--set", "audio.latency=0.02", "--json"]) == 0
    moved = __import__("json").loads(capsys.readouterr().out)
    assert moved["changed_takes"] == 6          # every onset moves by the latency's change


def test_rescore_refuses_a_run_without_takes(tmp_path, capsys):
    from zrob_imrl import cli
    from zrob_imrl.train import train

    midi = os.path.join(os.path.dirname(__file__), "..", "midi", "triplets.mid")
    run = train(midi=midi, episodes=1, steps=1, seed=0, quiet=True,
                overrides=[f"train.runs_dir={tmp_path}", "train.record=false"])
    assert not (run.path / TAKES).exists()
    assert cli.main(["rescore", str(run.path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no recorded takes" in err[0]


# ------------------------------------------------------------ the writer process


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"   # a zombie is dead
    except FileNotFoundError:
        return False


def _wait_until(cond, seconds: float = 60.0) -> bool:
    import time

    end = time.monotonic() + seconds
    while not cond() and time.monotonic() < end:
        time.sleep(0.02)
    return cond()


def test_the_writer_is_a_process_of_its_own_that_ignores_ctrl_c(tmp_path):
    rec = TakeRecorder(tmp_path, ARMS)
    pid = rec._proc.pid
    assert pid != os.getpid() and os.getsid(pid) != os.getsid(0)   # a session of its own: no terminal Ctrl-C
    audio = np.zeros(800, np.float32)
    rec.add(row(1, 1, 0), audio, 8000, -0.3)
    # the hand-over wakes nobody: the feeder finds the take by itself
    assert _wait_until(lambda: (tmp_path / TAKES / PENDING / f"e0001_s001{PART}").is_file())
    rec.flush()                                                     # it is up and running ...
    os.kill(pid, signal.SIGINT)                                     # ... and a Ctrl-C sent to it anyway
    rec.end_episode(1)
    rec.close()
    assert not _alive(pid) and rec._proc.returncode == 0
    assert rec.stats()["takes"] == 1 and rec.stats()["writer_cpu"] > 0
    assert len(read_takes(tmp_path, pending=False)) == 1
    with pytest.raises(DataError, match="closed"):
        rec.add(row(1, 2, 1))


def test_a_writer_that_dies_is_reported_once_with_its_status(tmp_path):
    rec = TakeRecorder(tmp_path, ARMS, audio=False)
    rec.add(row(1, 1, 0))
    rec.flush()
    os.kill(rec._proc.pid, signal.SIGKILL)
    rec.add(row(1, 2, 1))
    with pytest.raises(DataError, match=r"writer process ended \(exit status -9\)"):
        rec.flush()
    with pytest.raises(DataError, match="closed"):
        rec.add(row(1, 3, 2))
    rec.close()
    assert [t["step"] for t in read_takes(tmp_path).to_pylist()] == [1]   # the take before it is kept


def test_a_file_error_in_the_writer_reaches_the_loop_as_itself(tmp_path):
    from zrob_imrl.errors import FileError

    (tmp_path / TAKES).write_text("a file where the takes' directory goes")
    rec = TakeRecorder(tmp_path, ARMS, audio=False)
    rec.add(row(1, 1, 0))
    with pytest.raises(FileError, match=r"cannot create directory .*takes.* is a file"):
        rec.flush()
    rec.close()


def test_sigkill_of_the_loop_takes_the_writer_with_it(tmp_path):
    code = textwrap.dedent(f"""
        import sys, threading
        sys.path.insert(0, {str(os.path.dirname(__file__))!r})
        from test_data import row
        from zrob_imrl.data import TakeRecorder
        box = []
        t = threading.Thread(target=lambda: box.append(TakeRecorder({str(tmp_path)!r}, ("right", "left"))))
        t.start(); t.join()           # made on a thread that has ended: the writer stays
        rec = box[0]
        rec.add(row(1, 1, 0)); rec.flush()
        print(rec._proc.pid, flush=True)
        sys.stdin.read()
    """)
    p = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        pid = int(p.stdout.readline())
        assert _alive(pid)
    finally:
        p.kill()
        p.wait()
    assert _wait_until(lambda: not _alive(pid))
    assert len(read_takes(tmp_path)) == 1
