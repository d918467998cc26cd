"""Several seeds of one (pattern, setting) trained together in one process (issue 19).

    from zrob_imrl.group import Seat, train_group
    results = train_group([Seat("runs/s0", midi="midi/straight_eighths.mid", overrides=("seed=0",)),
                           Seat("runs/s1")])                     # a new run and a resumed one

Each seed is an ordinary run: its own run directory, metrics, checkpoint and ``run.json``,
made and resumed by :mod:`zrob_imrl.train`'s own :class:`~zrob_imrl.train.Trainer`, whose
loop (Algorithm 1) runs unchanged on a thread of its own (the seeds take turns, one
computing at a time); its rig and onset detector play its takes as in a single run.  What the seeds share is the learning: each trainer's
agent and internal model are stood in for by a seat (:class:`_SeatAgent`,
:class:`_SeatCuriosity`) whose ``act``, ``reward`` and ``update`` wait until every seed
at the same take has asked, and then one :class:`~zrob_imrl.agent.batched.BatchedSeeds`
computation answers them all, bit for bit as each seed alone would have been answered.
So a seed's run is the same run it would be on its own (``tests/test_group.py``
compares the files), and any of its directories resumes on its own with
``zrob train --resume``.

Seeds may start at different takes (a group resumed after a SIGKILL that came between
two seeds' checkpoints, or a seed resumed alone for a while): those behind learn in
batches of their own until they reach the others.  A seed that ends (finished, failed,
interrupted) leaves the group and the others go on.  The first Ctrl-C stops every seed
at its next step boundary, each with its checkpoint written; a second stops at once
(the last checkpoints stay, as after a SIGKILL).
"""

from __future__ import annotations

import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from .config import load_config
from .errors import ZRobError
from .train import Run, RunLock, Trainer, _deferred_interrupt, new_trainer, resumed_trainer

PHASES = ("act", "reward", "update")  # the learner's calls in each take of Algorithm 1, in order


class GroupError(ZRobError):
    """Seeds that cannot train together (other lengths of episode, networks or configs)."""


@dataclass(frozen=True)
class Seat:
    """One seed of a group: a new run at ``run_dir`` (``midi`` given: made as
    ``zrob train --midi MIDI [--config CONFIG] --set ...`` would) or a run to resume
    (extended to ``episodes`` if given, as ``zrob train --resume RUN --episodes N``)."""

    run_dir: Path | str
    midi: Path | str | None = None
    config: Path | str | None = None
    overrides: tuple[str, ...] = ()
    episodes: int | None = None


class _Rendezvous:
    """The seeds' learner calls, answered in batches: a batch is every seed whose next call
    is the earliest (take, phase) of the group, once all of them have made it.

    Its lock is also the seeds' *turn*: a seed's thread holds it while it runs its loop and
    lets go only while it waits for a batch (:meth:`call`), so one seed computes at a time
    and each runs from one call to the next without being switched out.  Left to the GIL,
    ten threads took turns every few milliseconds in the middle of their takes (and two ran
    at once where the FFT lets go of the GIL), each evicting the others' spectra from the
    caches: a seed's onset detection cost a fifth more CPU than in a single run (5.72
    against 4.81 ms a take, ``docs/performance.md``)."""

    def __init__(self, batched, starts: dict[int, int]) -> None:
        self.batched = batched
        self.cond = threading.Condition(threading.RLock())
        self.next = {k: (take, 0) for k, take in starts.items()}  # the key of each member's next call
        self.pending: dict[int, Any] = {}
        self.results: dict[int, Any] = {}

    def leave(self, k: int) -> None:
        with self.cond:
            self.next.pop(k, None)
            self.pending.pop(k, None)
            self.cond.notify_all()

    def call(self, k: int, phase: str, args: Any) -> Any:
        with self.cond:
            i = self.next[k][1]
            if PHASES[i] != phase:
                raise RuntimeError(f"seed {k} asked for {phase} where {PHASES[i]} was due")
            self.pending[k] = args
            while k not in self.results:
                batch = self._ready()
                if batch:
                    self._run(batch)
                    self.cond.notify_all()
                else:
                    self.cond.wait()
            out = self.results.pop(k)
        if isinstance(out, BaseException):
            raise out
        return out

    def _ready(self) -> list[int]:
        first = min(self.next.values())
        members = [k for k, key in self.next.items() if key == first]
        return members if all(k in self.pending for k in members) else []

    def _run(self, ks: list[int]) -> None:
        take, i = self.next[ks[0]]
        args = [self.pending.pop(k) for k in ks]
        for k in ks:
            self.next[k] = (take, i + 1) if i + 1 < len(PHASES) else (take + 1, 0)
        try:
            if PHASES[i] == "act":
                out = self.batched.act(ks, args)
            elif PHASES[i] == "reward":
                out = self.batched.reward(ks, *zip(*args))
            else:
                out = self.batched.update(ks)
        except BaseException as exc:  # noqa: BLE001 - each seed's loop gets it as its own step's error
            out = [exc] * len(ks)
        self.results.update(zip(ks, out))


class _Seat:
    """Seed ``k``'s learner: its own object for everything but the batched calls."""

    def __init__(self, own: Any, k: int, rv: _Rendezvous) -> None:
        self._own, self._k, self._rv = own, k, rv

    def __getattr__(self, name: str) -> Any:
        return getattr(self._own, name)

    def _synced(self) -> Any:
        """The seed's own object with its current weights (for a checkpoint or a policy)."""
        with self._rv.cond:
            self._rv.batched.store(self._k)
        return self._own

    def state_dict(self, *args: Any, **kwargs: Any) -> dict:
        return self._synced().state_dict(*args, **kwargs)

    def save(self, path: Any) -> None:
        self._synced().save(path)


class _SeatAgent(_Seat):
    def act(self, obs: Any, explore: bool = True) -> Any:
        if not explore:
            return self._synced().act(obs, explore=False)
        return self._rv.call(self._k, "act", obs)

    @property
    def start_action(self) -> Any:
        return self._synced().start_action

    def update(self) -> dict[str, float]:
        return self._rv.call(self._k, "update", None)


class _SeatCuriosity(_Seat):
    def reward(self, s: Any, a: Any, s_next: Any) -> float:
        return self._rv.call(self._k, "reward", (s, a, s_next))


def _open(seat: Seat) -> tuple[Trainer, RunLock]:
    if seat.midi is None:
        return resumed_trainer(Run.open(seat.run_dir), seat.episodes, quiet=True)
    return new_trainer(seat.midi, load_config(seat.config, seat.overrides), seat.run_dir, quiet=True)


def _check(trainers: Sequence[Trainer]) -> None:
    first = trainers[0]
    for t in trainers[1:]:
        if t.cfg.train.steps != first.cfg.train.steps:
            raise GroupError("the seeds of a group need one episode length (train.steps)")
        if t.cfg.train.threads != first.cfg.train.threads:
            raise GroupError("the seeds of a group need one number of torch threads (train.threads)")
        if t.env.observation_space.shape != first.env.observation_space.shape:
            raise GroupError("the seeds of a group need one observation size")


def train_group(seats: Sequence[Seat], log=sys.stderr) -> list[Run | BaseException]:
    """Train the seats' runs together; each one's :class:`~zrob_imrl.train.Run`, or the
    exception that ended it (a refused resume, a rig fault, ...), in the seats' order.

    A seat that cannot be opened (a run that is busy, done, or whose files are bad) is
    reported as its exception and the others train.  If the seeds' learners cannot be
    batched exactly (an optimizer ``agent.adam`` does not reproduce), they train one after
    another instead, each as a single run.
    """
    from .agent.batched import BatchedSeeds, batchable

    out: list[Run | BaseException | None] = [None] * len(seats)
    opened: list[tuple[int, Trainer, RunLock]] = []
    try:
        for i, seat in enumerate(seats):
            try:
                trainer, lock = _open(seat)
            except Exception as exc:  # noqa: BLE001 - this seat's error; the others go on
                out[i] = exc
                continue
            opened.append((i, trainer, lock))
        if opened:
            trainers = [t for _, t, _ in opened]
            _check(trainers)
            if not batchable([t.agent for t in trainers], [t.curiosity for t in trainers]):
                for i, trainer, lock in opened:
                    out[i] = _guarded(trainer, lock)
                opened = []
                return out  # type: ignore[return-value]
            trainers[0]._compile_first()  # the simulator, once for all, before the seeds' threads start
            batched = BatchedSeeds([t.agent for t in trainers], [t.curiosity for t in trainers])
            mine, opened = opened, []  # from here each seed's thread closes its own trainer and lock
            _together(mine, out, batched)
    finally:
        for _, trainer, lock in opened:  # given up before training: rigs and recorders closed
            trainer.close()
            lock.release()
    return out  # type: ignore[return-value]


def _guarded(trainer: Trainer, lock: RunLock) -> Run | BaseException:
    try:
        with lock:
            return trainer.train()
    except Exception as exc:  # noqa: BLE001 - reported per seed
        return exc


def _together(opened: list[tuple[int, Trainer, RunLock]], out: list, batched) -> None:
    """Each seed's loop on a thread of its own, their learning batched, until all have ended."""
    steps = opened[0][1].cfg.train.steps
    rv = _Rendezvous(batched, {k: t.episode * steps + t.step for k, (_, t, _) in enumerate(opened)})
    stop = threading.Event()
    for k, (_, trainer, _) in enumerate(opened):
        trainer.agent = _SeatAgent(trainer.agent, k, rv)
        trainer.curiosity = _SeatCuriosity(trainer.curiosity, k, rv)
        trainer.stop_flag = stop

    def seed(k: int, i: int, trainer: Trainer, lock: RunLock) -> None:
        with rv.cond:  # the seed's turn (see _Rendezvous), let go while it waits for a batch
            try:
                out[i] = _guarded(trainer, lock)
            except BaseException as exc:  # noqa: BLE001 - KeyboardInterrupt: interrupted, checkpoint written
                out[i] = exc
            finally:
                rv.leave(k)

    threads = [threading.Thread(target=seed, args=(k, i, t, lock), daemon=True, name=f"seed-{k}")
               for k, (i, t, lock) in enumerate(opened)]
    with _deferred_interrupt(stop):
        for th in threads:
            th.start()
        for th in threads:
            while th.is_alive():
                th.join(0.2)


__all__ = ["GroupError", "Seat", "train_group"]
