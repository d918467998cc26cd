"""``zrob train --pretrain CONFIG_OR_RUN``: start a run from another run's networks.

The source is a run directory (finished or interrupted) or a config file (for example
``zrob identify``'s fitted overlay), on which a run is first trained on the simulator.
What the new run takes from the source's last checkpoint (``docs/sim2real.md``):

- the actor, the critic and both target networks, with their Adam moments (the learning
  rates are the new config's), so fine-tuning continues the source's optimisation;
- the internal model (curiosity) and its Adam moments and reward statistics.

What it does not take, and why:

- the replay buffer, unless asked for (``buffer=True``, ``--pretrain-buffer``): the
  source's rewards are those of another rig (the fitted simulator); with the paper's
  buffer of 100 000 rows they would stay in most of every batch for the whole fine-tuning
  and pull the critic towards the simulator's rewards (``docs/sim2real.md`` has the
  measurement).  Carried, its rows are the new run's first transitions (they count in
  ``DDPG.steps`` and ``replay.bin``, not as takes);
- the counters (takes, episodes, gradient steps), the exploration noise and the random
  streams: the new run counts only its own takes and draws from its own seed;
- the curiosity's episode memory, which is reset at every episode anyway.

Everything the new run needs is in its own first checkpoint, so ``--resume`` never reads
the source again.  The checks (pattern, arms, network shapes) run before anything is
written; a mismatch is one :class:`PretrainError`.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from .config import Config, load_config
from .train import Run, RunError, RunLock

PRETRAIN_EPISODES = 200  # the paper's N: on the simulator takes are cheap


class PretrainError(RunError):
    """The pretraining source is missing, or does not fit the new run."""


@dataclass
class Source:
    """A pretraining source: its run, the checkpoint state, and what run.json records of it."""

    run: Run
    state: dict
    record: dict
    rows: tuple | None = None  # the replay buffer's rows, oldest first, when carried over


def _pattern_doc(midi: Path, cfg: Config) -> dict:
    from .score import load_midi

    return load_midi(midi, cfg).to_dict()


def _shape(cfg: Config) -> dict:
    """The sizes the networks are built with, for a config (as the trainer builds them)."""
    from .audio.features import n_bins
    from .latent import action_dim

    a = cfg.agent
    return {"observation": n_bins(cfg), "action": action_dim(cfg), "actor": list(a.actor_hidden),
            "critic": [list(a.critic_state_hidden), list(a.critic_action_hidden), list(a.critic_merged_hidden)]}


def _state_shape(state: dict) -> dict:
    ag = state["agent"]
    c = ag["config"]
    return {"observation": int(ag["obs_dim"]), "action": int(ag["act_dim"]), "actor": list(c["actor_hidden"]),
            "critic": [list(c["critic_state_hidden"]), list(c["critic_action_hidden"]),
                       list(ag["critic_merged_hidden"])]}


def _check_fits(src_cfg: Config, src_midi: Path, src_state_shape: dict, what: str, midi: Path, cfg: Config) -> None:
    """Refuse a source of another pattern, other arms or other network shapes."""
    if src_cfg.arm_names != cfg.arm_names:
        raise PretrainError(f"{what} drives the arms {src_cfg.arm_names}, the new run {cfg.arm_names}")
    if _pattern_doc(src_midi, cfg) != _pattern_doc(midi, cfg):
        raise PretrainError(f"{what} learned another pattern than {str(midi)!r}; "
                            "pretrain on a run of the same MIDI pattern")
    mine = _shape(cfg)
    for key, label in (("observation", "observation size"), ("action", "action size"),
                       ("actor", "actor layers"), ("critic", "critic layers")):
        if src_state_shape[key] != mine[key]:
            raise PretrainError(f"{what} has {label} {src_state_shape[key]}, the new run's config "
                                f"{mine[key]}; the networks must have the same shapes")


def _buffer_rows(run: Run, state: dict) -> tuple:
    """The source's replay buffer at its checkpoint, oldest row first (obs, act, rew, next_obs, done)."""
    import numpy as np

    from .agent.ddpg import ReplayBuffer
    from .agent.replaylog import ReplayLog

    ag = state["agent"]
    buf = ReplayBuffer(int(ag["buffer"]["capacity"]), int(ag["obs_dim"]), int(ag["act_dim"]))
    buf.load_state_dict(ag["buffer"])
    stored = int(state.get("replay_rows", ag["steps"]))
    if "replay_rows" in state:
        ReplayLog(run.path / "replay.bin", buf).restore(buf, stored)
    slots = np.arange(stored - len(buf), stored) % buf.capacity
    return tuple(a[slots].copy() for a in (buf.obs, buf.act, buf.rew, buf.next_obs, buf.done))


def from_run(path: str | Path, midi: Path, cfg: Config, buffer: bool = False) -> Source:
    """The last checkpoint of a run directory, checked against the new run's pattern and config
    (with ``buffer``, also its replay buffer's rows)."""
    from .agent import load_state

    p = Path(path)
    try:
        run = Run.open(p)
    except RunError as exc:
        raise PretrainError(f"pretrain source: {exc}") from None
    what = f"pretrain run {str(p)!r}"
    with RunLock(run.path):  # not while another process trains in it (a consistent checkpoint)
        if not (run.path / "checkpoint.pt").exists():
            raise PretrainError(f"{what} has no checkpoint (it stopped before its first take)")
        src_cfg, info = run.cfg, run.info
        state = load_state(run.path / "checkpoint.pt", "zrob-run")
        try:
            shape = _state_shape(state)
        except (KeyError, TypeError) as exc:
            raise PretrainError(f"{what}: its checkpoint does not hold an agent ({exc})") from None
        _check_fits(src_cfg, run.midi, shape, what, midi, cfg)
        rows = _buffer_rows(run, state) if buffer else None
    steps = int(src_cfg.train.steps)
    episode, step = int(state["episode"]), int(state["step"])
    record = {"path": str(run.path.resolve()), "run_id": run.path.name, "rig": src_cfg.rig,
              "status": info.get("status"), "episodes": episode, "takes": episode * steps + step,
              "intrinsic": bool(info.get("intrinsic")), "replay_rows": 0}
    return Source(run, state, record, rows)


def sim_config(config: str | Path, cfg: Config, episodes: int) -> Config:
    """The simulator a CONFIG source pretrains on: the new run's config, the file over it,
    ``rig: sim`` unless the file names a rig, ``episodes`` episodes, takes not recorded."""
    import yaml

    from .fsio import read_text

    p = Path(config)
    try:
        doc = yaml.safe_load(read_text(p)) or {}
    except yaml.YAMLError:
        raise PretrainError(f"pretrain config {str(p)!r} is not valid YAML") from None
    sets = [f"train.episodes={int(episodes)}", "train.record=false"]
    if not (isinstance(doc, dict) and "rig" in doc):
        sets.insert(0, "rig=sim")
    return load_config(p, sets, base=cfg)


def from_config(config: str | Path, midi: Path, cfg: Config, episodes: int | None, quiet: bool,
                buffer: bool = False) -> Source:
    """Train a run on the simulator of ``config`` (same MIDI, seed and agent), then use it."""
    from .train import train

    episodes = PRETRAIN_EPISODES if episodes is None else int(episodes)
    sim = sim_config(config, cfg, episodes)
    _check_fits(sim, midi, _shape(sim), f"pretrain config {str(config)!r}", midi, cfg)
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    root = Path(cfg.train.runs_dir)
    base = f"{stamp}-{midi.stem}-pretrain"
    run_dir, n = root / base, 2
    while run_dir.exists():
        run_dir, n = root / f"{base}-{n}", n + 1
    if not quiet:
        import sys

        sys.stderr.write(f"pretraining on the simulator of {config} ({episodes} episodes) in {run_dir}\n")
    run = train(midi=midi, cfg=sim, quiet=quiet, run_dir=run_dir)
    source = from_run(run.path, midi, cfg, buffer)
    source.record["config"] = str(Path(config).resolve())
    return source


def resolve(pretrain: str | Path, midi: Path, cfg: Config, episodes: int | None = None,
            quiet: bool = False, buffer: bool = False) -> Source:
    """A run directory is used as it is; a file is a config to pretrain on first."""
    p = Path(pretrain)
    if p.is_dir():
        if episodes is not None:
            raise PretrainError("--pretrain-episodes is for a CONFIG source; a run directory is used as it is")
        return from_run(p, midi, cfg, buffer)
    if p.is_file():
        return from_config(p, midi, cfg, episodes, quiet, buffer)
    raise PretrainError(f"pretrain source {str(p)!r} not found (a run directory or a config file)")


def apply(trainer: Any, source: Source) -> None:
    """Give a new trainer the source's networks (see the module docstring); write run.json."""
    from .fsio import atomic_write_text

    src = source.state["agent"]
    agent = trainer.agent
    for name in ("actor", "critic", "actor_target", "critic_target"):
        getattr(agent, name).load_state_dict(src[name])
    for name, lr in (("actor_opt", agent.cfg.actor_lr), ("critic_opt", agent.cfg.critic_lr)):
        opt = getattr(agent, name)  # agent.adam.Adam (or torch.optim.Adam)
        opt.load_state_dict(copy.deepcopy(src[name]))  # never share Adam moments with the source
        for group in opt.param_groups:
            group["lr"] = lr
    cur, csrc = trainer.curiosity, source.state["curiosity"]
    cur.model.load_state_dict(csrc["model"])
    cur.opt.load_state_dict(copy.deepcopy(csrc["opt"]))
    for group in cur.opt.param_groups:
        group["lr"] = cur.cfg.lr
    cur.stats.load_state_dict(csrc["stats"])
    if source.rows is not None:  # the newest rows that fit, as this run's first transitions
        n = min(len(source.rows[2]), agent.buffer.capacity)
        for row in zip(*(a[len(a) - n:] for a in source.rows)):
            agent.buffer.add(*row)
        agent.steps = n
        source.record["replay_rows"] = n
    info = trainer.run.info
    info["pretrained_from"] = source.record
    atomic_write_text(trainer.run.path / "run.json", json.dumps(info, indent=2) + "\n")


__all__ = ["PretrainError", "Source", "resolve", "from_run", "from_config", "sim_config", "apply",
           "PRETRAIN_EPISODES"]
