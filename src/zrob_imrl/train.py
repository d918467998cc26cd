"""Algorithm 1: training with intrinsic motivation, in run directories that survive crashes.

    run = zrob_imrl.train(midi="midi/straight_eighths.mid", intrinsic=True)

A run directory ``runs/<date-time>-<midi>-<ext|int>/`` holds:

``config.yaml``    the resolved config          ``pattern.mid``  the MIDI file played
``metrics.jsonl``  one line per step            ``checkpoint.pt`` the complete state
``policy.pt``      the final agent              ``best.json``    the best action found
``run.json``       what was asked for and how far it got; ``audio/`` optional takes
``replay.bin``     the replay buffer's rows, appended at each checkpoint (it counts them)
``lock``           the PID of the process training in it (see :class:`RunLock`)
``curves.json``    the episodic sums of r, r_ext and r_int (written by ``zrob sweep``)

A finished run *kept* without its large files (a sweep's results in git: only run.json,
config.yaml, pattern.mid, best.json, eval.json and curves.json) still gives its learning
curves (:meth:`Run.episode_sums`) and its outcome, but cannot be played or resumed.

Episodes and steps are counted from 1 wherever a person reads them: the progress bar's
"episode 8/200 step 7/25", the ``episode`` and ``step`` of every ``metrics.jsonl`` row and
of ``best.json``, and the take's file name ``audio/e0008_s007.wav`` all name the same
take, the 7th of the 8th episode (``Trainer.episode`` and ``Trainer.step`` count from 0).
Every saved take carries the pattern time of its first sample (``save_audio(t0=...)``).

The checkpoint (agent, internal model, rig position, best action, metrics length) is
written atomically after every episode and when the run is interrupted, so
``zrob train --resume RUN`` continues where it stopped; in the simulated rig with a fixed
seed a resumed run ends with the same metrics as an uninterrupted one.  Ctrl-C lets the
current take finish, writes the checkpoint and says how to resume; a second Ctrl-C
stops at once.  Whatever happens, the rig is closed (motors safe).

Every file a reader picks up is written atomically (:mod:`zrob_imrl.fsio`), so a crash
or a full disk leaves the last whole checkpoint, config and ``run.json``; ``metrics.jsonl``
is append-only and a resume cuts it back to the checkpoint.  One process at a time trains
in a run directory: a second one gets :class:`RunBusyError` naming the holder's PID.
``train(resume=RUN, episodes=N)`` extends (or shortens, down to the episodes already
done) a run, a finished one included.  ``train(pretrain=RUN_OR_CONFIG)`` starts a new run
from another run's networks (:mod:`zrob_imrl.pretrain`; ``run.json`` says which, under
``pretrained_from``).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import sys
import threading
import time
import types
from contextlib import contextmanager
from dataclasses import dataclass, replace
from datetime import datetime
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

from .config import Config, config_from_dict, load_config, save_config, with_overrides
from .errors import ZRobError
from .fsio import atomic_write_bytes, atomic_write_text, file_error, make_dir, read_text
from .memory import hold_freed_memory
from .score import load_midi

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no advisory lock, the run is not guarded
    fcntl = None  # type: ignore[assignment]

RUN_FILES = ("config.yaml", "pattern.mid", "metrics.jsonl", "checkpoint.pt", "run.json")
REPLAY_FILE = "replay.bin"
CURVES_FILE = "curves.json"
CURVE_KEYS = ("r", "r_ext", "r_int")
#: what a finished run is kept with when its large files are dropped (a sweep's results in git)
KEPT_FILES = ("run.json", "config.yaml", "pattern.mid", "best.json", "eval.json", CURVES_FILE)
LOCK_FILE = "lock"


class RunError(ZRobError):
    """A run directory is missing, incomplete or does not fit the request."""


class RunBusyError(RunError):
    """Another process is training in the run directory."""


class RunLock:
    """An exclusive ``flock`` on ``RUN/lock`` while a process trains in the run.

    The holder's PID is written into the file for the message another process gets.
    The kernel drops the lock when its holder dies (even by SIGKILL), so a stale lock
    file from a killed run is simply taken over.
    """

    def __init__(self, run_dir: str | Path) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_FILE
        self.fd: int | None = None

    def acquire(self) -> "RunLock":
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise file_error(exc, "write", self.path) from None
        try:
            if fcntl is not None:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            os.ftruncate(fd, 0)
            os.lseek(fd, 0, os.SEEK_SET)
            os.write(fd, f"{os.getpid()}\n".encode())
        except BlockingIOError:
            pid = self._holder(fd)
            os.close(fd)
            raise RunBusyError(f"run {str(self.run_dir)!r} is in use by process {pid} (it is training "
                               "there); wait for it to end or stop it, then resume") from None
        except OSError as exc:
            os.close(fd)
            raise file_error(exc, "lock", self.path) from None
        self.fd = fd
        return self

    @staticmethod
    def _holder(fd: int) -> str:
        """The PID in the lock file; the holder writes it right after locking, so wait a moment."""
        for _ in range(200):
            os.lseek(fd, 0, os.SEEK_SET)
            text = os.read(fd, 32).decode(errors="replace").strip()
            if text:
                return text
            time.sleep(0.01)
        return "(unknown PID)"

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            os.ftruncate(self.fd, 0)  # no PID left behind for a reader to take as the holder
        except OSError:
            pass
        os.close(self.fd)  # drops the flock
        self.fd = None

    def __enter__(self) -> "RunLock":
        return self if self.fd is not None else self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


@dataclass
class Run:
    """A run directory and what is in it."""

    path: Path

    @property
    def cfg(self) -> Config:
        import yaml

        path = self.path / "config.yaml"
        try:
            data = yaml.safe_load(read_text(path))
        except yaml.YAMLError:
            raise RunError(f"{str(path)!r} is not valid YAML") from None
        return _recorded_detector(config_from_dict(data), self.path / "run.json")

    @property
    def info(self) -> dict:
        return _read_json(self.path / "run.json")

    @property
    def midi(self) -> Path:
        return self.path / "pattern.mid"

    def metrics(self) -> list[dict]:
        """Every complete line of ``metrics.jsonl``."""
        out = []
        path = self.path / "metrics.jsonl"
        if path.exists():
            for line in read_text(path).splitlines():
                if line.strip():
                    try:
                        out.append(json.loads(line))
                    except json.JSONDecodeError:
                        break  # a line cut off by a crash: the checkpoint ends before it
        return out

    def episode_sums(self) -> dict[str, np.ndarray]:
        """Per complete episode, the sums of ``r``, ``r_ext`` and ``r_int`` (arrays of one
        length): from ``metrics.jsonl``, or from ``curves.json`` where a kept run holds only that."""
        m = self.metrics()
        if not m and (self.path / CURVES_FILE).exists():
            doc = _read_json(self.path / CURVES_FILE)
            return {k: np.asarray(doc[k], dtype=float) for k in CURVE_KEYS}
        steps = int(self.info["steps"])
        episodes = len(m) // steps
        return {k: np.array([x[k] or 0.0 for x in m[: episodes * steps]], dtype=float).reshape(episodes, steps).sum(axis=1)
                for k in CURVE_KEYS}

    def write_curves(self) -> Path:
        """``curves.json``: :meth:`episode_sums`, all a kept run needs for its learning curves."""
        sums = self.episode_sums()
        path = self.path / CURVES_FILE
        atomic_write_text(path, json.dumps({"episodes": len(sums["r"]), **{k: v.tolist() for k, v in sums.items()}}) + "\n")
        return path

    @property
    def best(self) -> dict | None:
        p = self.path / "best.json"
        return _read_json(p) if p.exists() else None

    @classmethod
    def open(cls, path: str | Path) -> "Run":
        p = Path(path)
        if not p.is_dir():
            raise RunError(f"run directory {str(p)!r} not found")
        missing = [f for f in ("config.yaml", "pattern.mid", "run.json") if not (p / f).exists()]
        if missing:
            raise RunError(f"{str(p)!r} is not a zrob run directory (missing {', '.join(missing)})")
        return cls(p)


def _recorded_detector(cfg: Config, info_path: Path) -> Config:
    """``cfg`` with ``onsets.model: ""`` (the shipped model) read as the shipped model the run
    recorded (``run.json``'s SHA-256), if that is an older one the package still ships
    (``onset_model.SHIPPED``): a run keeps the detector its rewards came from when it is
    resumed, evaluated or kept in a sweep, after the newest shipped model has changed."""
    if cfg.onsets.method != "learned" or cfg.onsets.model != "":
        return cfg
    try:
        info = _read_json(info_path)
    except ZRobError:
        return cfg
    had = info.get("onset_model") if isinstance(info, dict) else None
    if not isinstance(had, dict) or had.get("file") != "" or not isinstance(had.get("sha256"), str):
        return cfg
    from .audio.onset_model import model_digest, shipped_name

    if had["sha256"] == model_digest(""):
        return cfg
    name = shipped_name(had["sha256"])
    return cfg if name is None else replace(cfg, onsets=replace(cfg.onsets, model=name))


def _read_json(path: Path) -> Any:
    try:
        return json.loads(read_text(path))
    except json.JSONDecodeError:
        raise RunError(f"{str(path)!r} is not valid JSON") from None


def episodic_groups(runs: Iterable[Run]) -> dict[str, dict]:
    """Episodic sums of r, r_ext and r_int per run, grouped by pattern and reward setting.

    Returns ``{"<midi> int|ext": {"intrinsic": bool, "r": (runs, episodes), "r_ext": ..., "r_int": ...}}``
    over the complete episodes that all runs of a group share (for ``plots.plot_training``).
    """
    groups: dict[str, dict] = {}
    for run in runs:
        info, sums = run.info, run.episode_sums()
        if len(sums["r"]) == 0:
            continue
        label = f"{Path(info['midi']).stem} {'int' if info['intrinsic'] else 'ext'}"
        g = groups.setdefault(label, {"intrinsic": bool(info["intrinsic"]), "rows": []})
        g["rows"].append(sums)
    for g in groups.values():
        rows = g.pop("rows")
        n = min(len(r["r"]) for r in rows)
        for k in CURVE_KEYS:
            g[k] = np.stack([r[k][:n] for r in rows])
    return groups


def _json_value(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, (np.floating,)):
        return _json_value(float(x))
    if isinstance(x, np.ndarray):
        return [_json_value(v) for v in x.tolist()]
    return x


def _new_run_dir(cfg: Config, midi: Path, intrinsic: bool) -> Path:
    """A new, empty run directory under ``train.runs_dir`` (mkdir claims the name, no race)."""
    root = make_dir(cfg.train.runs_dir)
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    base = f"{stamp}-{midi.stem}-{'int' if intrinsic else 'ext'}"
    path, n = root / base, 2
    while True:
        try:
            path.mkdir()
            return path
        except FileExistsError:
            path, n = root / f"{base}-{n}", n + 1
        except OSError as exc:
            raise file_error(exc, "create a run directory in", root) from None


@contextmanager
def _deferred_interrupt(flag: threading.Event | None = None) -> Iterator[threading.Event]:
    """First Ctrl-C sets the event (the loop stops at the next step boundary); a second raises.

    ``flag``: the event to set (a group of seeds, :mod:`zrob_imrl.group`, shares one among
    its loops, which run on threads of their own where no signal handler can be installed).
    """
    flag = threading.Event() if flag is None else flag
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, frame):
        if flag.is_set():
            raise KeyboardInterrupt
        flag.set()
        sys.stderr.write("\nstopping after this take (Ctrl-C again to stop now)\n")

    old = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, old)


class Trainer:
    """Algorithm 1 over one run directory (new or resumed)."""

    def __init__(self, run: Run, cfg: Config, quiet: bool = False, save_audio: bool = False,
                 save_onsets: bool = False) -> None:
        import torch

        from .agent import DDPG, Curiosity
        from .env import DrumEnv

        torch.set_num_threads(cfg.train.threads)
        self.run, self.cfg, self.quiet = run, cfg, quiet
        self.save_audio, self.save_onsets = save_audio, save_onsets
        info = run.info
        self.intrinsic = bool(info["intrinsic"])
        self.env = DrumEnv(cfg, midi=run.midi)
        k = self.env.observation_space.shape[0]
        d = self.env.action_space.shape[0]
        seed = cfg.seed
        a = cfg.agent
        self.agent = DDPG(k, d, a, seed=seed, critic_merged_hidden=a.critic_merged_hidden, ou_dt=a.ou_dt)
        # the internal model has the critic's architecture (section 3.4)
        self.curiosity = Curiosity(k, d, cfg.curiosity, seed=seed + 1, state_hidden=a.critic_state_hidden,
                                   action_hidden=a.critic_action_hidden, merged_hidden=a.critic_merged_hidden)
        self.episode, self.step, self.obs = 0, 0, np.zeros(k, np.float32)
        self.best: dict | None = None
        self.metrics_bytes = 0
        self.elapsed = 0.0
        self.in_step = False
        self.recorder = None
        self.stop_flag: threading.Event | None = None  # set to stop at the next step boundary
        if cfg.train.record:  # every take as a dataset (zrob_imrl.data), written off the loop's thread
            from .data import TakeRecorder

            try:
                self.recorder = TakeRecorder(run.path, cfg.arm_names)
            except BaseException:
                self.env.close()  # motors commanded safe on a hardware rig
                raise

    def close(self) -> None:
        """Close the rig (motors safe) and the take recorder (its writer process ends):
        for a trainer given up before :meth:`train`, which closes both itself."""
        try:
            self.env.close()
        finally:
            self._close_recorder()

    # ------------------------------------------------------------- checkpoints

    @property
    def checkpoint_path(self) -> Path:
        return self.run.path / "checkpoint.pt"

    @property
    def replay_log(self):
        """The run's ``replay.bin``: the replay buffer's rows, appended per checkpoint
        (:mod:`zrob_imrl.agent.replaylog`), so the checkpoint itself stays small."""
        from .agent.replaylog import ReplayLog

        log = getattr(self, "_replay_log", None)
        if log is None:
            log = self._replay_log = ReplayLog(self.run.path / REPLAY_FILE, self.agent.buffer)
        return log

    def save_checkpoint(self) -> None:
        from .agent import save_state

        if self.recorder is not None:  # a checkpoint never covers a take that is not on disk
            if self.step == 0 and self.episode > 0:
                self.recorder.end_episode(self.episode)   # the episode just finished (from 1)
            else:
                self.recorder.flush()

        rows = self.replay_log.append(self.agent.buffer, self.agent.steps)  # fsync-ed before the checkpoint
        save_state(self.checkpoint_path, "zrob-run", {
            "agent": self.agent.state_dict(buffer=False), "replay_rows": rows,
            "curiosity": self.curiosity.state_dict(),
            "episode": self.episode, "step": self.step, "obs": self.obs.tolist(),
            "rig_takes": int(getattr(self.env.rig, "takes", 0)), "metrics_bytes": self.metrics_bytes,
            "best": json.dumps(self.best), "elapsed": self.elapsed,
        })
        self._write_info()

    def load_checkpoint(self, episodes: int | None = None) -> None:
        """Restore the state of the checkpoint; with ``episodes``, make the run that long.

        The run cannot be made shorter than the episodes it has done (or started): that is
        refused before anything in the run directory changes.
        """
        from .agent import DDPG, Curiosity, load_state

        state = load_state(self.checkpoint_path, "zrob-run")
        if episodes is not None:
            self._check_length(episodes, int(state["episode"]), int(state["step"]))
        self.agent = DDPG.from_state_dict(state["agent"])
        self._replay_log = None
        if "replay_rows" in state:  # else a checkpoint that holds the buffer (written before replay.bin)
            self.replay_log.restore(self.agent.buffer, int(state["replay_rows"]))
        self.curiosity = Curiosity.from_state_dict(state["curiosity"])
        self.episode, self.step = int(state["episode"]), int(state["step"])
        self.obs = np.asarray(state["obs"], np.float32)
        if hasattr(self.env.rig, "takes"):
            self.env.rig.takes = int(state["rig_takes"])
        self.env.t = self.step
        self.metrics_bytes = int(state["metrics_bytes"])
        self.best = json.loads(state["best"])
        self.elapsed = float(state["elapsed"])
        metrics = self.run.path / "metrics.jsonl"
        try:
            with open(metrics, "r+b") as f:  # drop what was logged after the checkpoint
                f.truncate(self.metrics_bytes)
        except OSError as exc:
            raise file_error(exc, "write", metrics) from None
        if episodes is not None:
            self._set_episodes(episodes)
        if self.recorder is not None:  # takes after the checkpoint are redone: keep them aside
            from .data import set_aside_after

            set_aside_after(self.run.path, self.episode + 1, self.step)

    def _check_length(self, episodes: int, done: int, step: int) -> None:
        least = done + (1 if step else 0)
        if episodes < least:
            started = f" and started episode {done + 1}" if step else ""
            raise RunError(f"{str(self.run.path)!r} has done {done} episode{'s' * (done != 1)}{started}; "
                           f"it cannot be cut to {episodes} (give at least {least})")
        with_overrides(self.cfg, [f"train.episodes={episodes}"])  # a ConfigError if out of range

    def _set_episodes(self, episodes: int) -> None:
        """Make the run ``episodes`` long: config.yaml, run.json and (unless quiet) stderr say so."""
        old = self.cfg.train.episodes
        self.cfg = with_overrides(self.cfg, [f"train.episodes={episodes}"])
        save_config(self.cfg, self.run.path / "config.yaml")
        self._write_info()
        if not self.quiet:
            sys.stderr.write(f"{'extending' if episodes > old else 'shortening'} run {self.run.path} "
                             f"from {old} to {episodes} episodes\n")

    def record_start(self) -> None:
        """run.json: where the run starts, the untrained policy's action for s_0 = 0 and its
        stroke parameters (before warm-up and noise), so that sweeps can show the spread."""
        from .latent import action_to_params

        a = self.agent.start_action
        info = self.run.info
        info["start_action"] = [round(float(x), 6) for x in a]
        info["start_params"] = {arm: {"f": round(p.f, 4), "A": round(p.A, 4)}
                                for arm, p in action_to_params(a, self.cfg).items()}
        atomic_write_text(self.run.path / "run.json", json.dumps(info, indent=2) + "\n")

    def _write_info(self, status: str | None = None) -> None:
        info = self.run.info
        total = self.cfg.train.episodes * self.cfg.train.steps
        done = self.episode * self.cfg.train.steps + self.step
        info.update({"episodes": self.cfg.train.episodes, "steps_done": done, "steps_total": total,
                     "episode": self.episode,
                     "elapsed_s": round(self.elapsed, 3)})
        if status:
            info["status"] = status
        atomic_write_text(self.run.path / "run.json", json.dumps(info, indent=2) + "\n")

    # ---------------------------------------------------------------- the loop

    def _one_step(self, log) -> dict:
        self.in_step = True  # until the step is complete (agent, rig and log moved on together)
        s = self.obs
        a = self.agent.act(s, explore=True)
        s2, r_ext, _, _, info = self.env.step(a)
        r_int = self.curiosity.reward(s, a, s2)  # updates p with the new observation (Alg. 2)
        r = self.curiosity.combine(r_ext, r_int) if self.intrinsic else r_ext
        self.agent.store(s, a, r, s2, False)
        losses = self.agent.update()
        # counted from 1 in the files, as in the console (see the module docstring)
        row = {"episode": self.episode + 1, "step": self.step + 1, "action": [float(x) for x in a],
               "params": info["params"], "r_ext": r_ext, "r_int": r_int, "r": r,
               "onsets": len(info["onsets"]), "timing_error_ms": info["timing_error_ms"],
               "extra": info["extra"], "missed": info["missed"]}
        row.update({k: float(v) for k, v in losses.items()})
        if self.save_onsets:
            row["onset_times"] = [float(t) for t in info["onsets"].times]
            row["onset_strengths"] = [float(x) for x in info["onsets"].strengths]
        if self.save_audio:
            from .audio.capture import save_audio

            take = info["take"]
            save_audio(self.run.path / "audio" / f"e{row['episode']:04d}_s{row['step']:03d}.wav",
                       take.audio, take.sr, t0=take.t0)
        if self.recorder is not None:
            self._record(row, info)
        if self.best is None or r_ext > self.best["r_ext"]:
            self.best = {"action": row["action"], "params": info["params"], "r_ext": r_ext,
                         "episode": row["episode"], "step": row["step"]}
        line = (json.dumps({k: _json_value(v) for k, v in row.items()}) + "\n").encode()
        try:
            log.write(line)
            log.flush()
        except OSError as exc:  # a cut line is dropped on resume (the checkpoint ends before it)
            raise file_error(exc, "write", self.run.path / "metrics.jsonl") from None
        self.metrics_bytes += len(line)
        self.obs = s2
        self.step += 1
        self.in_step = False
        return row

    def _record(self, row: dict, info: dict) -> None:
        """Hand the take to the recorder (``docs/data.md``): returns at once."""
        from .data import take_row

        take = info["take"]
        data = take_row(row["episode"], row["step"], take, info["plan"], info["onsets"], self.cfg,
                        {arm: (p["f"], p["A"]) for arm, p in info["params"].items()},
                        retakes=int(info.get("retakes", 0)),
                        take_no=self.episode * self.cfg.train.steps + self.step,
                        action=row["action"], r_ext=row["r_ext"], r_int=row["r_int"], r=row["r"],
                        extra=row["extra"], missed=row["missed"],
                        timing_error_ms=_json_value(row["timing_error_ms"]))
        hardware = self.cfg.rig != "sim"
        self.recorder.add(data, take.audio, take.sr, take.t0, telemetry=take.telemetry if hardware else None)

    def _close_recorder(self) -> None:
        if self.recorder is not None:
            recorder, self.recorder = self.recorder, None
            recorder.close()

    def train(self) -> Run:
        import torch
        from tqdm import tqdm

        # the thread that runs the loop computes with the configured number of threads: the
        # setting is the calling thread's own (OpenMP's and MKL's), and a thread that never
        # set it runs MKL's small products on every core, with other sums (other bits than
        # the same run on the main thread) and more CPU time; a group's seeds run here on
        # threads of their own (tests/test_group.py)
        torch.set_num_threads(self.cfg.train.threads)
        hold_freed_memory()  # a take's arrays reuse the last take's pages (memory.py)
        N, T = self.cfg.train.episodes, self.cfg.train.steps
        total = N * T
        done = self.episode * T + self.step
        try:
            self._compile_first()  # before the bar, so that its time-left estimate leaves it out
        except KeyboardInterrupt:
            self.close()
            self._interrupted()
        except BaseException:
            self.close()
            self._mark_failed()
            raise
        tty = sys.stderr.isatty()  # in a log file, a line every half minute is enough
        bar = tqdm(total=total, initial=done, disable=self.quiet, file=sys.stderr, unit="take",
                   dynamic_ncols=True, desc=f"episode {self.episode + 1}/{N}",
                   mininterval=0.2 if tty else 30.0)
        recent: list[float] = []
        interrupted = False
        try:
            self._write_info("running")
            with _deferred_interrupt(self.stop_flag) as stop, self._open_log() as log:
                while self.episode < N:
                    if self.step == 0:
                        self.curiosity.reset()          # Algorithm 1: reset memory per episode
                        self.agent.reset_noise()
                        self.obs, _ = self.env.reset()
                    self.env.t = self.step
                    while self.step < T:
                        t0 = time.perf_counter()
                        row = self._one_step(log)
                        self.elapsed += time.perf_counter() - t0
                        recent = (recent + [row["r"]])[-T:]
                        bar.update(1)
                        bar.set_description(f"episode {self.episode + 1}/{N} step {self.step}/{T}",
                                            refresh=False)
                        # the last take's rewards, then r's mean over the last T takes
                        bar.set_postfix({"r_ext": f"{row['r_ext']:.3f}", "r_int": f"{row['r_int']:.2g}",
                                         "r": f"{row['r']:.3f}",
                                         f"r(mean {len(recent)})": f"{np.mean(recent):.3f}"},
                                        refresh=False)
                        if stop.is_set():
                            raise KeyboardInterrupt
                    self.episode, self.step = self.episode + 1, 0
                    self.save_checkpoint()
                self._finish()
        except KeyboardInterrupt:
            interrupted = True
        except BaseException:
            self._mark_failed()
            raise
        finally:
            bar.close()
            self.env.close()  # motors commanded safe on a hardware rig
            self._close_recorder()  # every take handed over is on disk
        if interrupted:
            self._interrupted()
        return self.run

    def _interrupted(self) -> None:
        """Checkpoint, say where the run stopped and how to resume, and raise KeyboardInterrupt.

        A second Ctrl-C inside a take leaves the agent, rig and log half-moved-on: then the
        last checkpoint stays (the resumed run redoes that take and ends as an uninterrupted one).
        """
        saved = "the last checkpoint stays" if self.in_step else "checkpoint written"
        if not self.in_step:
            self.save_checkpoint()
        self._write_info("interrupted")
        where = (f"after episode {self.episode + 1} step {self.step}" if self.step
                 else f"after episode {self.episode}" if self.episode else "before the first take")
        sys.stderr.write(f"interrupted {where}: {saved}; "
                         f"resume with: zrob train --resume {self.run.path}\n")
        raise KeyboardInterrupt

    def _compile_first(self) -> None:
        """Compile the simulator (numba, once per install) with a take of its own, announced.

        The take is played on a rig of its own, so the run's takes stay as they would be.
        """
        if self.cfg.rig != "sim":
            return
        from .sim.arm import needs_compile

        if not needs_compile():
            return
        if not self.quiet:
            sys.stderr.write("compiling the simulator, once per install (about 30 s)\n")
            sys.stderr.flush()
        from .env import DrumEnv

        env = DrumEnv(self.cfg, pattern=self.env.pattern)
        try:
            env.evaluate(np.zeros(env.action_space.shape, np.float32))
        finally:
            env.close()

    def _open_log(self):
        path = self.run.path / "metrics.jsonl"
        try:
            return open(path, "ab")
        except OSError as exc:
            raise file_error(exc, "write", path) from None

    def _mark_failed(self) -> None:
        """A fault mid-step: the last checkpoint stays as it is (consistent); say the run failed."""
        try:
            self._write_info("failed")
        except Exception:  # noqa: BLE001 - never mask the original error
            pass

    def _finish(self) -> None:
        self.agent.save(self.run.path / "policy.pt")
        atomic_write_text(self.run.path / "best.json", json.dumps(_clean(self.best), indent=2) + "\n")
        self._write_info("done")


def _clean(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    return _json_value(x)


def start_run(midi: str | Path, cfg: Config, intrinsic: bool, run_dir: str | Path | None = None) -> Run:
    """Create a run directory for ``midi`` with the resolved config and the pattern.

    ``run_dir``: make the run there (a new directory) instead of a date-stamped one under
    ``train.runs_dir`` (a sweep names its runs by pattern, setting and seed).
    """
    run, lock = _create_run(midi, cfg, intrinsic, run_dir)
    lock.release()
    return run


def _create_run(midi: str | Path, cfg: Config, intrinsic: bool,
                run_dir: str | Path | None = None) -> tuple[Run, RunLock]:
    """:func:`start_run`, holding the run's lock from the moment the directory exists.

    ``run.json`` is written last, so a directory is only a run (:meth:`Run.open`) once it is
    whole; if a file cannot be written the directory is removed again.
    """
    midi = Path(midi)
    load_midi(midi, cfg)  # refuse a bad file before making anything
    path = _new_run_dir(cfg, midi, intrinsic) if run_dir is None else _named_run_dir(run_dir)
    lock = None
    try:
        lock = RunLock(path).acquire()
        save_config(cfg, path / "config.yaml")
        try:
            pattern = midi.read_bytes()
        except OSError as exc:
            raise file_error(exc, "read", midi) from None
        atomic_write_bytes(path / "pattern.mid", pattern)
        atomic_write_bytes(path / "metrics.jsonl", b"")
        info = {"midi": midi.name, "intrinsic": intrinsic, "seed": cfg.seed,
                "created": datetime.now().isoformat(timespec="seconds"),
                "episodes": cfg.train.episodes, "steps": cfg.train.steps, "status": "started"}
        detector = onset_model_record(cfg)
        if detector:
            info["onset_model"] = detector
        atomic_write_text(path / "run.json", json.dumps(info, indent=2) + "\n")
    except BaseException:
        if lock is not None:
            lock.release()
        shutil.rmtree(path, ignore_errors=True)
        raise
    return Run(path), lock


def onset_model_record(cfg: Config) -> dict | None:
    """What a run records of its onset detector: the ``onsets.model`` file (``""``: the shipped
    one) and its SHA-256; None for ``onsets.method: rules``, which uses no model."""
    if cfg.onsets.method != "learned":
        return None
    from .audio.onset_model import model_digest

    return {"file": cfg.onsets.model, "sha256": model_digest(cfg.onsets.model)}


def onset_model_mismatch(info: dict, cfg: Config) -> str | None:
    """Why the onset model ``cfg`` would detect with is not the one the run (``run.json``:
    ``info``) was trained with, or None if it is (or the run predates the record)."""
    had = info.get("onset_model")
    if not isinstance(had, dict) or "sha256" not in had:
        return None
    now = onset_model_record(cfg)
    if now is not None and now["sha256"] == had["sha256"]:
        return None
    what = repr(had.get("file")) if had.get("file") else "the shipped one"
    if now is None:
        return f"it was trained with the onset model {what} and the config now says onsets.method: rules"
    return (f"it was trained with the onset model {what} (SHA-256 {str(had['sha256'])[:12]}), and that "
            f"model is now {now['sha256'][:12]}: its rewards would come from another detector")


def _named_run_dir(run_dir: str | Path) -> Path:
    """A new run directory at exactly ``run_dir`` (its parents are made); an existing one is refused."""
    path = Path(run_dir)
    make_dir(path.parent)
    try:
        path.mkdir()
    except FileExistsError:
        raise RunError(f"run directory {str(path)!r} already exists") from None
    except OSError as exc:
        raise file_error(exc, "create", path) from None
    return path


def train(midi: str | Path | None = None, intrinsic: bool | None = None, episodes: int | None = None,
          steps: int | None = None, seed: int | None = None, cfg: Config | None = None,
          config: str | Path | None = None, overrides: Iterable[str] = (), resume: str | Path | None = None,
          quiet: bool = False, save_audio: bool = False, save_onsets: bool = False,
          run_dir: str | Path | None = None, pretrain: str | Path | None = None,
          pretrain_episodes: int | None = None, pretrain_buffer: bool = False) -> Run:
    """Run Algorithm 1 and return the :class:`Run`; ``resume`` continues a run directory.

    ``run_dir`` names the new run's directory (default: date-stamped under ``train.runs_dir``).
    ``episodes``, ``steps``, ``seed`` and ``intrinsic`` override the config's
    ``train.episodes``, ``train.steps``, ``seed`` and ``train.intrinsic``.  With ``resume``
    only ``episodes`` may be given: it extends the run (a finished one too) to that many
    episodes, or shortens it down to the episodes already done.  While a process trains
    in a run directory it holds the run's lock; a second one raises :class:`RunBusyError`.

    ``pretrain``: start from the networks of a run directory, or of a run first trained on
    the simulator of a config file for ``pretrain_episodes`` episodes (:mod:`zrob_imrl.pretrain`);
    ``pretrain_buffer``: and its replay buffer's rows.
    """
    if resume is not None:
        given = [name for name, value in (("midi", midi), ("intrinsic", intrinsic), ("steps", steps),
                                          ("seed", seed), ("cfg", cfg), ("config", config),
                                          ("pretrain", pretrain), ("pretrain_episodes", pretrain_episodes),
                                          ("pretrain_buffer", pretrain_buffer or None)) if value is not None]
        if given or list(overrides):
            raise RunError(f"a resumed run keeps its own config and MIDI file; only episodes=N may change "
                           f"(got {', '.join(given + (['overrides'] if list(overrides) else []))})")
        return _resume(Run.open(resume), episodes, quiet=quiet, save_audio=save_audio, save_onsets=save_onsets)
    if midi is None:
        raise RunError("train needs a MIDI file (midi=...) or a run to resume")
    sets = list(overrides)
    for key, value in (("train.episodes", episodes), ("train.steps", steps), ("seed", seed),
                       ("train.intrinsic", intrinsic)):
        if value is not None:
            sets.append(f"{key}={json.dumps(value)}")
    cfg = load_config(config, sets, base=cfg)
    source = None
    if pretrain is not None:  # checked (and a CONFIG source trained) before the new run exists
        from . import pretrain as pre

        source = pre.resolve(pretrain, Path(midi), cfg, pretrain_episodes, quiet=quiet, buffer=pretrain_buffer)
    elif pretrain_episodes is not None or pretrain_buffer:
        raise RunError("pretrain_episodes and pretrain_buffer need pretrain=CONFIG_OR_RUN")
    trainer, lock = new_trainer(midi, cfg, run_dir, source, quiet=quiet, save_audio=save_audio,
                                save_onsets=save_onsets)
    with lock:
        return trainer.train()


def new_trainer(midi: str | Path, cfg: Config, run_dir: str | Path | None = None, source: Any = None,
                **kw: Any) -> tuple[Trainer, RunLock]:
    """A new run for ``midi`` and its :class:`Trainer`, ready to :meth:`~Trainer.train`,
    with the run's lock held (the caller releases it); ``source``: the networks to start
    from (:func:`zrob_imrl.pretrain.resolve`)."""
    run, lock = _create_run(midi, cfg, cfg.train.intrinsic, run_dir)
    try:
        trainer = Trainer(run, cfg, **kw)
        try:
            if source is not None:
                from . import pretrain as pre

                pre.apply(trainer, source)
            trainer.record_start()
            trainer.save_checkpoint()  # so that even a run killed in its first take can be resumed
        except BaseException:
            trainer.close()
            raise
    except BaseException:
        lock.release()
        raise
    return trainer, lock


def _resume(run: Run, episodes: int | None, **kw: Any) -> Run:
    """Continue ``run`` from its checkpoint (holding its lock), extended to ``episodes`` if given."""
    trainer, lock = resumed_trainer(run, episodes, **kw)
    with lock:
        return trainer.train()


def resumed_trainer(run: Run, episodes: int | None = None, **kw: Any) -> tuple[Trainer, RunLock]:
    """The :class:`Trainer` of ``run`` from its checkpoint (extended to ``episodes`` if
    given), with the run's lock held (the caller releases it)."""
    lock = RunLock(run.path).acquire()
    try:
        if not (run.path / "checkpoint.pt").exists():
            raise RunError(f"{str(run.path)!r} has no checkpoint (it stopped before its first take); "
                           "start it again")
        cfg = run.cfg
        why = onset_model_mismatch(run.info, cfg)
        if why:
            raise RunError(f"cannot resume {str(run.path)!r}: {why}; put that model back, or start a new run")
        if episodes is None or episodes == cfg.train.episodes:
            if run.info.get("status") == "done":
                n = cfg.train.episodes
                raise RunError(f"{str(run.path)!r} is already complete ({n} episode{'s' * (n != 1)}); "
                               f"--episodes N with N > {n} extends it")
            episodes = None
        trainer = Trainer(run, cfg, **kw)
        try:
            trainer.load_checkpoint(episodes=episodes)
        except BaseException:
            trainer.close()
            raise
    except BaseException:
        lock.release()
        raise
    return trainer, lock


class _TrainModule(types.ModuleType):
    """This module, callable: ``zrob_imrl.train(...)`` is :func:`train`.

    The package exposes ``train`` as a function for notebooks (``z.train(midi=...)``), but
    ``zrob_imrl.train`` is also this submodule, and importing a submodule sets the
    package attribute to the module.  Making the module callable keeps both spellings:
    ``z.train(...)`` and ``from zrob_imrl.train import Run, train``.
    """

    def __call__(self, *args: Any, **kwargs: Any) -> Run:
        return train(*args, **kwargs)


sys.modules[__name__].__class__ = _TrainModule
