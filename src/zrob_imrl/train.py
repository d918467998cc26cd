"""Algorithm 1: training with intrinsic motivation, in run directories that survive crashes.

    run = zrob_imrl.train(midi="midi/straight_eighths.mid", intrinsic=True)

A run directory ``runs/<date-time>-<midi>-<ext|int>/`` holds:

``config.yaml``    the resolved config          ``pattern.mid``  the MIDI file played
``metrics.jsonl``  one line per step            ``checkpoint.pt`` the complete state
``policy.pt``      the final agent              ``best.json``    the best action found
``run.json``       what was asked for and how far it got; ``audio/`` optional takes

The checkpoint (agent, internal model, rig position, best action, metrics length) is
written atomically after every episode and when the run is interrupted, so
``zrob train --resume RUN`` continues where it stopped; in the simulated rig with a fixed
seed a resumed run ends with the same metrics as an uninterrupted one.  Ctrl-C lets the
current take finish, writes the checkpoint and says how to resume; a second Ctrl-C
stops at once.  Whatever happens, the rig is closed (motors safe).
"""

from __future__ import annotations

import json
import math
import shutil
import signal
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

from .config import Config, config_from_dict, load_config, save_config
from .errors import ZRobError
from .score import load_midi

RUN_FILES = ("config.yaml", "pattern.mid", "metrics.jsonl", "checkpoint.pt", "run.json")


class RunError(ZRobError):
    """A run directory is missing, incomplete or does not fit the request."""


@dataclass
class Run:
    """A run directory and what is in it."""

    path: Path

    @property
    def cfg(self) -> Config:
        import yaml

        return config_from_dict(yaml.safe_load((self.path / "config.yaml").read_text()))

    @property
    def info(self) -> dict:
        return json.loads((self.path / "run.json").read_text())

    @property
    def midi(self) -> Path:
        return self.path / "pattern.mid"

    def metrics(self) -> list[dict]:
        """Every complete line of ``metrics.jsonl``."""
        out = []
        path = self.path / "metrics.jsonl"
        if path.exists():
            for line in path.read_text().splitlines():
                if line.strip():
                    try:
                        out.append(json.loads(line))
                    except json.JSONDecodeError:
                        break  # a line cut off by a crash: the checkpoint ends before it
        return out

    @property
    def best(self) -> dict | None:
        p = self.path / "best.json"
        return json.loads(p.read_text()) if p.exists() else None

    @classmethod
    def open(cls, path: str | Path) -> "Run":
        p = Path(path)
        if not p.is_dir():
            raise RunError(f"run directory {str(p)!r} not found")
        missing = [f for f in ("config.yaml", "pattern.mid", "run.json") if not (p / f).exists()]
        if missing:
            raise RunError(f"{str(p)!r} is not a zrob run directory (missing {', '.join(missing)})")
        return cls(p)


def episodic_groups(runs: Iterable[Run]) -> dict[str, dict]:
    """Episodic sums of r, r_ext and r_int per run, grouped by pattern and reward setting.

    Returns ``{"<midi> int|ext": {"intrinsic": bool, "r": (runs, episodes), "r_ext": ..., "r_int": ...}}``
    over the complete episodes that all runs of a group share (for ``plots.plot_training``).
    """
    groups: dict[str, dict] = {}
    for run in runs:
        info, m = run.info, run.metrics()
        steps = int(info["steps"])
        episodes = len(m) // steps
        if episodes == 0:
            continue
        label = f"{Path(info['midi']).stem} {'int' if info['intrinsic'] else 'ext'}"
        g = groups.setdefault(label, {"intrinsic": bool(info["intrinsic"]), "rows": []})
        g["rows"].append({k: np.array([x[k] or 0.0 for x in m[: episodes * steps]]).reshape(episodes, steps).sum(axis=1)
                          for k in ("r", "r_ext", "r_int")})
    for g in groups.values():
        rows = g.pop("rows")
        n = min(len(r["r"]) for r in rows)
        for k in ("r", "r_ext", "r_int"):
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
    root = Path(cfg.train.runs_dir)
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    base = f"{stamp}-{midi.stem}-{'int' if intrinsic else 'ext'}"
    path, n = root / base, 2
    while path.exists():
        path, n = root / f"{base}-{n}", n + 1
    path.mkdir(parents=True)
    return path


@contextmanager
def _deferred_interrupt() -> Iterator[threading.Event]:
    """First Ctrl-C sets the event (the loop stops at the next step boundary); a second raises."""
    flag = threading.Event()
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

    # ------------------------------------------------------------- checkpoints

    @property
    def checkpoint_path(self) -> Path:
        return self.run.path / "checkpoint.pt"

    def save_checkpoint(self) -> None:
        from .agent import save_state

        save_state(self.checkpoint_path, "zrob-run", {
            "agent": self.agent.state_dict(), "curiosity": self.curiosity.state_dict(),
            "episode": self.episode, "step": self.step, "obs": self.obs.tolist(),
            "rig_takes": int(getattr(self.env.rig, "takes", 0)), "metrics_bytes": self.metrics_bytes,
            "best": json.dumps(self.best), "elapsed": self.elapsed,
        })
        self._write_info()

    def load_checkpoint(self) -> None:
        from .agent import DDPG, Curiosity, load_state

        state = load_state(self.checkpoint_path, "zrob-run")
        self.agent = DDPG.from_state_dict(state["agent"])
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
        with open(metrics, "r+b") as f:  # drop what was logged after the checkpoint
            f.truncate(self.metrics_bytes)

    def _write_info(self, status: str | None = None) -> None:
        info = self.run.info
        total = self.cfg.train.episodes * self.cfg.train.steps
        done = self.episode * self.cfg.train.steps + self.step
        info.update({"steps_done": done, "steps_total": total, "episode": self.episode,
                     "elapsed_s": round(self.elapsed, 3)})
        if status:
            info["status"] = status
        (self.run.path / "run.json").write_text(json.dumps(info, indent=2) + "\n")

    # ---------------------------------------------------------------- the loop

    def _one_step(self, log) -> dict:
        s = self.obs
        a = self.agent.act(s, explore=True)
        s2, r_ext, _, _, info = self.env.step(a)
        r_int = self.curiosity.reward(s, a, s2)  # updates p with the new observation (Alg. 2)
        r = self.curiosity.combine(r_ext, r_int) if self.intrinsic else r_ext
        self.agent.store(s, a, r, s2, False)
        losses = self.agent.update()
        row = {"episode": self.episode, "step": self.step, "action": [float(x) for x in a],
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
            save_audio(self.run.path / "audio" / f"e{self.episode:04d}_s{self.step:03d}.wav", take.audio, take.sr)
        if self.best is None or r_ext > self.best["r_ext"]:
            self.best = {"action": row["action"], "params": info["params"], "r_ext": r_ext,
                         "episode": self.episode, "step": self.step}
        line = (json.dumps({k: _json_value(v) for k, v in row.items()}) + "\n").encode()
        log.write(line)
        log.flush()
        self.metrics_bytes += len(line)
        self.obs = s2
        self.step += 1
        return row

    def train(self) -> Run:
        from tqdm import tqdm

        N, T = self.cfg.train.episodes, self.cfg.train.steps
        total = N * T
        done = self.episode * T + self.step
        tty = sys.stderr.isatty()  # in a log file, a line every half minute is enough
        bar = tqdm(total=total, initial=done, disable=self.quiet, file=sys.stderr, unit="take",
                   dynamic_ncols=True, desc=f"episode {self.episode + 1}/{N}",
                   mininterval=0.2 if tty else 30.0)
        recent: list[float] = []
        interrupted = False
        try:
            with _deferred_interrupt() as stop, open(self.run.path / "metrics.jsonl", "ab") as log:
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
                        bar.set_postfix(r=f"{np.mean(recent):.3f}", r_ext=f"{row['r_ext']:.3f}",
                                        r_int=f"{row['r_int']:.2g}", refresh=False)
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
        if interrupted:
            self.save_checkpoint()
            self._write_info("interrupted")
            sys.stderr.write(f"interrupted at episode {self.episode + 1}, step {self.step}: checkpoint "
                             f"written; resume with: zrob train --resume {self.run.path}\n")
            raise KeyboardInterrupt
        return self.run

    def _mark_failed(self) -> None:
        """A fault mid-step: the last checkpoint stays as it is (consistent); say the run failed."""
        try:
            self._write_info("failed")
        except Exception:  # noqa: BLE001 - never mask the original error
            pass

    def _finish(self) -> None:
        self.agent.save(self.run.path / "policy.pt")
        (self.run.path / "best.json").write_text(json.dumps(_clean(self.best), indent=2) + "\n")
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
    midi = Path(midi)
    load_midi(midi, cfg)  # refuse a bad file before making anything
    if run_dir is None:
        path = _new_run_dir(cfg, midi, intrinsic)
    else:
        path = Path(run_dir)
        try:
            path.mkdir(parents=True)
        except FileExistsError:
            raise RunError(f"run directory {str(path)!r} already exists") from None
    save_config(cfg, path / "config.yaml")
    shutil.copyfile(midi, path / "pattern.mid")
    (path / "metrics.jsonl").write_bytes(b"")
    (path / "run.json").write_text(json.dumps({
        "midi": midi.name, "intrinsic": intrinsic, "seed": cfg.seed, "created": datetime.now().isoformat(timespec="seconds"),
        "episodes": cfg.train.episodes, "steps": cfg.train.steps, "status": "started"}, indent=2) + "\n")
    return Run(path)


def train(midi: str | Path | None = None, intrinsic: bool | None = None, episodes: int | None = None,
          steps: int | None = None, seed: int | None = None, cfg: Config | None = None,
          config: str | Path | None = None, overrides: Iterable[str] = (), resume: str | Path | None = None,
          quiet: bool = False, save_audio: bool = False, save_onsets: bool = False,
          run_dir: str | Path | None = None) -> Run:
    """Run Algorithm 1 and return the :class:`Run`; ``resume`` continues a run directory.

    ``run_dir`` names the new run's directory (default: date-stamped under ``train.runs_dir``).
    ``episodes``, ``steps``, ``seed`` and ``intrinsic`` override the config's
    ``train.episodes``, ``train.steps``, ``seed`` and ``train.intrinsic``.
    """
    if resume is not None:
        run = Run.open(resume)
        if not (run.path / "checkpoint.pt").exists():
            raise RunError(f"{str(run.path)!r} has no checkpoint (it stopped before its first take); "
                           "start it again")
        if run.info.get("status") == "done":
            raise RunError(f"{str(run.path)!r} is already complete")
        trainer = Trainer(run, run.cfg, quiet=quiet, save_audio=save_audio, save_onsets=save_onsets)
        trainer.load_checkpoint()
        return trainer.train()
    if midi is None:
        raise RunError("train needs a MIDI file (midi=...) or a run to resume")
    sets = list(overrides)
    for key, value in (("train.episodes", episodes), ("train.steps", steps), ("seed", seed),
                       ("train.intrinsic", intrinsic)):
        if value is not None:
            sets.append(f"{key}={json.dumps(value)}")
    cfg = load_config(config, sets, base=cfg)
    run = start_run(midi, cfg, cfg.train.intrinsic, run_dir=run_dir)
    trainer = Trainer(run, cfg, quiet=quiet, save_audio=save_audio, save_onsets=save_onsets)
    trainer.save_checkpoint()  # so that even a run killed in its first take can be resumed
    return trainer.train()
