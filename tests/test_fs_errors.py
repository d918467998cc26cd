"""File-system errors in every zrob command: one line, exit 2, and no half-written file.

Read-only and full disks are real tmpfs mounts where the sandbox allows ``mount`` (root);
a full disk is also simulated by an ``fsync`` that fails with ENOSPC, as NFS and quota
file systems report it, so the checkpoint case runs everywhere.
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest

from zrob_imrl.agent.state import load_state
from zrob_imrl.cli import main
from zrob_imrl.errors import FileError
from zrob_imrl.fsio import atomic_write_text
from zrob_imrl.train import Run, train

ROOT = Path(__file__).resolve().parent.parent
MIDI = ROOT / "midi" / "straight_eighths.mid"
ARGS = dict(episodes=1, steps=3, seed=7)


def zrob(capsys, *args: str) -> tuple[int, str, str]:
    """``zrob ARGS`` in this process (a traceback would fail the test): code, stdout, stderr."""
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def one_error_line(err: str, *words: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert ": error: " in lines[0] and "Traceback" not in err
    for w in words:
        assert w in lines[0], lines[0]


def _mount(path: Path, options: str) -> None:
    path.mkdir(exist_ok=True)
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")


@pytest.fixture
def mounts(tmp_path):
    """``mounts(name, options)``: a fresh tmpfs under tmp_path, unmounted afterwards."""
    made: list[Path] = []

    def make(name: str, options: str) -> Path:
        path = tmp_path / name
        _mount(path, options)
        made.append(path)
        return path

    yield make
    for path in reversed(made):
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


@pytest.fixture(scope="module")
def done_run(tmp_path_factory) -> Run:
    return train(midi=MIDI, quiet=True, overrides=[f"train.runs_dir={tmp_path_factory.mktemp('runs')}"], **ARGS)


def test_train_runs_dir_that_cannot_be_made(tmp_path, mounts, capsys):
    (tmp_path / "afile").write_text("x")
    for runs_dir, words in ((tmp_path / "afile", ["afile': it exists as a file"]),
                            (tmp_path / "afile" / "sub", ["afile' is a file"]),
                            ("/proc/zrob-no-such-dir", ["/proc/zrob-no-such-dir", "No such file or directory"])):
        code, _, err = zrob(capsys, "train", "--midi", MIDI, "--episodes", 1, "--steps", 1, "--runs-dir", runs_dir,
                            "--quiet")
        assert code == 2
        one_error_line(err, "zrob train: error: cannot create directory", *words)
    ro = mounts("ro", "ro,size=64k")
    code, _, err = zrob(capsys, "train", "--midi", MIDI, "--episodes", 1, "--steps", 1, "--runs-dir", ro, "--quiet")
    assert code == 2
    one_error_line(err, f"cannot create a run directory in '{ro}'", "Read-only file system")
    assert os.listdir(ro) == []


def test_train_runs_dir_on_a_file_as_a_real_process(tmp_path):
    (tmp_path / "afile").write_text("x")
    out = subprocess.run([sys.executable, "-m", "zrob_imrl", "train", "--midi", str(MIDI), "--runs-dir",
                          str(tmp_path / "afile"), "--quiet"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    one_error_line(out.stderr, "it exists as a file")


def test_every_output_flag_on_an_unwritable_place(done_run, tmp_path, mounts, capsys):
    ro = mounts("ro", "ro,size=64k")
    (tmp_path / "afile").write_text("x")
    wav = tmp_path / "take.wav"
    assert zrob(capsys, "sim", "--midi", MIDI, "--audio", wav)[0] == 0
    run = str(done_run.path)
    cases = [
        (["plot", run, "--out", "/proc/zrob-x"], "cannot create directory '/proc/zrob-x'"),
        (["plot", run, "--out", tmp_path / "afile"], "it exists as a file"),
        (["plot", run, "--out", ro], "Read-only file system"),
        (["play", "--run", run, "--save-audio", tmp_path / "afile"], "it exists as a file"),
        (["play", "--run", run, "--save-audio", ro], "Read-only file system"),
        (["play", "--run", run, "--export-midi", ro / "x.mid"], "Read-only file system"),
        (["play", "--run", run, "--plot", "/proc/zrob-x.png"], "No such file or directory"),
        (["play", "--run", run, "--plot", tmp_path / "fig.nosuchformat"], "plots are written as"),
        (["sim", "--midi", MIDI, "--audio", ro / "x.wav"], "Read-only file system"),
        (["sim", "--midi", MIDI, "--plot", ro / "x.png"], "Read-only file system"),
        (["onsets", wav, "--plot", ro / "x.png"], "Read-only file system"),
    ]
    for args, words in cases:
        code, _, err = zrob(capsys, *args)
        assert code == 2, (args, err)
        one_error_line(err, f"zrob {args[0]}: error: ", words)
    assert os.listdir(ro) == []
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_full_disk_leaves_no_partial_file(tmp_path, monkeypatch):
    """The target keeps its old bytes, the temporary file is gone, the error names the path."""
    target = tmp_path / "run.json"
    atomic_write_text(target, "old\n")
    real = os.fsync

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(FileError, match=r"cannot write '.*run.json': No space left on device"):
        atomic_write_text(target, "new\n" * 1000)
    monkeypatch.setattr(os, "fsync", real)
    assert target.read_text() == "old\n" and os.listdir(tmp_path) == ["run.json"]


def _resume_onto_a_full_disk(capsys, tmp_path, monkeypatch, *sets: str):
    """Train one episode, then resume to two with every large file's fsync failing with
    ENOSPC (small files such as run.json still fit): (run path, old checkpoint, stderr)."""
    code, _, err = zrob(capsys, "train", "--midi", MIDI, "--episodes", 1, "--steps", 3, "--seed", 7,
                        "--runs-dir", tmp_path, "--quiet", *sets)
    assert code == 0, err
    (path,) = tmp_path.glob("*")
    before = (path / "checkpoint.pt").read_bytes()
    real = os.fsync

    def full_for_big_files(fd):
        if os.fstat(fd).st_size > 100_000:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd)

    monkeypatch.setattr(os, "fsync", full_for_big_files)
    code, _, err = zrob(capsys, "train", "--resume", path, "--episodes", 2, "--quiet")
    monkeypatch.setattr(os, "fsync", real)
    assert code == 2
    return path, before, err


def test_a_full_disk_during_training_keeps_the_checkpoint(tmp_path, monkeypatch, capsys):
    """The second episode's checkpoint cannot be written: exit 2, the first one stays loadable.
    (Takes are not recorded here: a recorded take's FLAC would hit the full disk first.)"""
    path, before, err = _resume_onto_a_full_disk(capsys, tmp_path, monkeypatch, "--set", "train.record=false")
    one_error_line(err, f"cannot write '{path / 'checkpoint.pt'}': No space left on device")
    assert (path / "checkpoint.pt").read_bytes() == before
    assert load_state(path / "checkpoint.pt", "zrob-run")["episode"] == 1
    assert Run(path).info["status"] == "failed" and Run(path).cfg.train.episodes == 2
    assert not list(path.glob(".*.tmp"))
    code, _, err = zrob(capsys, "train", "--resume", path, "--quiet")
    assert code == 0, err
    m = Run(path).metrics()
    assert [(x["episode"], x["step"]) for x in m] == [(e, s) for e in range(1, 3) for s in range(1, 4)]


def test_a_real_full_tmpfs(tmp_path, mounts, capsys):
    """A tmpfs with room for a run but not for its next checkpoint; then room again."""
    disk = mounts("disk", "size=4m")
    code, _, err = zrob(capsys, "train", "--midi", MIDI, "--episodes", 1, "--steps", 3, "--seed", 7,
                        "--runs-dir", disk / "runs", "--quiet", "--set", "train.record=false")
    assert code == 0, err
    (path,) = (disk / "runs").glob("*")
    before = {p.name: p.read_bytes() for p in path.iterdir()}
    filler = disk / "filler"
    with open(filler, "wb") as f:  # fill it, then leave 150 kB: small files fit, a checkpoint does not
        try:
            while True:
                f.write(b"\0" * 65536)
                f.flush()
        except OSError as exc:
            assert exc.errno == errno.ENOSPC
    os.truncate(filler, filler.stat().st_size - 150_000)
    code, _, err = zrob(capsys, "train", "--resume", path, "--episodes", 2, "--quiet")
    assert code == 2
    one_error_line(err, "No space left on device")
    assert (path / "checkpoint.pt").read_bytes() == before["checkpoint.pt"]
    assert (path / "policy.pt").read_bytes() == before["policy.pt"]
    assert load_state(path / "checkpoint.pt", "zrob-run")["episode"] == 1
    Run(path).info, Run(path).cfg  # whole files (they parse)
    assert not list(path.glob(".*.tmp"))
    filler.unlink()
    code, _, err = zrob(capsys, "train", "--resume", path, "--quiet")
    assert code == 0, err
    m = Run(path).metrics()
    assert [(x["episode"], x["step"]) for x in m] == [(e, s) for e in range(1, 3) for s in range(1, 4)]


def test_calibrate_save_into_a_config_on_a_read_only_disk(tmp_path, mounts, capsys):
    disk = mounts("cfg", "size=64k")
    cfg = disk / "rig.yaml"
    cfg.write_text("# my rig\naudio:\n  latency: 0.5\n")
    done = subprocess.run(["mount", "-o", "remount,ro", str(disk)], capture_output=True)
    assert done.returncode == 0, done.stderr
    code, _, err = zrob(capsys, "calibrate", "--strokes", 2, "--config", cfg, "--save",
                        "--set", "acoustics.latency=0.03")
    assert code == 2
    one_error_line(err, f"cannot write '{cfg}': Read-only file system")
    assert cfg.read_text() == "# my rig\naudio:\n  latency: 0.5\n"


def test_calibrate_save_keeps_the_file_mode_and_a_symlink(tmp_path):
    from zrob_imrl.calibrate import save_latency

    real = tmp_path / "real.yaml"
    real.write_text("audio:\n  latency: 0.5\n")
    real.chmod(0o640)
    link = tmp_path / "rig.yaml"
    link.symlink_to(real)
    save_latency(link, 0.02)
    assert link.is_symlink() and (real.stat().st_mode & 0o777) == 0o640
    assert "latency: 0.020000" in real.read_text()
    assert sorted(os.listdir(tmp_path)) == ["real.yaml", "rig.yaml"]


def test_train_save_audio_where_the_audio_directory_cannot_be(tmp_path, capsys):
    code, _, err = zrob(capsys, "train", "--midi", MIDI, "--episodes", 1, "--steps", 2, "--runs-dir", tmp_path,
                        "--quiet", "--set", "train.record=false")  # recorded takes would have made audio/
    assert code == 0, err
    (path,) = tmp_path.glob("*")
    (path / "audio").write_text("not a directory")
    before = (path / "checkpoint.pt").read_bytes()
    code, _, err = zrob(capsys, "train", "--resume", path, "--episodes", 2, "--save-audio", "--quiet")
    assert code == 2
    one_error_line(err, f"cannot create directory '{path / 'audio'}': it exists as a file")
    assert (path / "checkpoint.pt").read_bytes() == before and Run(path).info["status"] == "failed"


def test_main_maps_a_stray_file_system_error_and_keeps_other_os_errors(monkeypatch, capsys):
    """The last resort in main(): an OSError naming a file is one line; one naming none is a bug."""
    import zrob_imrl.cli as cli

    def stray(args):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), "some/dir")

    monkeypatch.setattr(cli, "cmd_config", stray)
    code, _, err = zrob(capsys, "config")
    assert code == 2
    one_error_line(err, "zrob config: error: cannot access 'some/dir': Is a directory")

    def device(args):
        raise OSError(errno.EIO, "input/output error on the bus")

    monkeypatch.setattr(cli, "cmd_config", device)
    with pytest.raises(OSError, match="bus"):
        main(["config"])


def test_a_full_disk_while_recording_a_take_is_one_line_and_keeps_the_checkpoint(tmp_path, monkeypatch, capsys):
    """The recorder's FLAC cannot be written: the same one line and exit 2, the checkpoint stays."""
    path, before, err = _resume_onto_a_full_disk(capsys, tmp_path, monkeypatch)
    one_error_line(err, f"cannot write '{path / 'audio' / 'e0002_s001.flac'}': No space left on device")
    assert (path / "checkpoint.pt").read_bytes() == before
    code, _, err = zrob(capsys, "train", "--resume", path, "--quiet")
    assert code == 0, err
    from zrob_imrl.data import read_takes

    assert [(r["episode"], r["step"]) for r in read_takes(path).to_pylist()] == [
        (e, s) for e in range(1, 3) for s in range(1, 4)]
