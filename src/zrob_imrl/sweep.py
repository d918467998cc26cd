"""Sweeps: a grid of ordinary runs (patterns x named settings x seeds) on Ray, resumable.

    zrob sweep configs/sweeps/paper.yaml --out sweeps/paper
    zrob sweep --report sweeps/paper

A grid file (YAML; pattern paths are relative to the grid file's directory)::

    name: paper
    patterns: [../../midi/straight_eighths.mid, ../../midi/triplets.mid]
    seeds: [0, 1]                 # or {from: 0, count: 10}
    episodes: 200                 # optional: the config's train.episodes otherwise
    steps: 25                     # optional: train.steps
    set: []                       # optional: overrides for every run
    settings:
      ext: {intrinsic: false}
      int: {intrinsic: true, set: ["curiosity.beta=1"], baseline: ext}
    evaluate: {takes: 10}         # plays of each final policy for the report

A setting's ``baseline`` names the setting it is compared with in the report (paired on
the same pattern and seed); without it, a setting named ``ext`` if the grid has one.

Every run is a run directory ``OUT/runs/<pattern>/<setting>/seed-<n>``; a sweep started
again skips the finished runs (and their files), resumes the others from their
checkpoints and starts afresh those that had none.  The whole grid is checked before
anything starts.  The report (``zrob_imrl.sweep_report``) is made from the run
directories alone; each run's outcome (``outcome.evaluate``) is kept in ``RUN/eval.json``.

The seeds of one (pattern, setting) are trained together, up to ``group_seeds`` of them
(``--group-seeds``, default 10) in one Ray task on one CPU (:mod:`zrob_imrl.group`: their
learning batched, each run byte for byte the run it would be alone, in its own
directory); the groups are made small enough that the cluster's CPUs all get one when
there are runs enough.  ``--group-seeds 1`` makes every run a task of its own.
"""

from __future__ import annotations

import difflib
import json
import logging
import math
import os
import re
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import yaml

from .config import load_config, to_dict
from .errors import ZRobError
from .score import load_midi
from .train import CURVES_FILE, Run, onset_model_mismatch, train

GRID_KEYS = ("name", "patterns", "seeds", "episodes", "steps", "set", "settings", "evaluate")
SETTING_KEYS = ("intrinsic", "set", "baseline")
SEED_KEYS = ("from", "count")
EVALUATE_KEYS = ("takes",)
#: the setting every other is compared with when the grid names no baseline
DEFAULT_BASELINE = "ext"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
INSTALL_HINT = 'zrob sweep needs Ray: pip install -e ".[sweep]"'
#: seeds of one (pattern, setting) trained together in one task by default (zrob_imrl.group)
GROUP_SEEDS = 10


class SweepError(ZRobError):
    """A grid file, a sweep directory or the Ray cluster does not fit the request."""


# ----------------------------------------------------------------------- the grid


@dataclass(frozen=True)
class Setting:
    """A named variant of the training: the reward and config overrides, and the setting
    the report compares it with (None: the default, :func:`baselines`)."""

    name: str
    intrinsic: bool = False
    sets: tuple[str, ...] = ()
    baseline: str | None = None


@dataclass
class Grid:
    """Patterns x settings x seeds, with the run length and the report's evaluation."""

    name: str
    patterns: list[Path]
    seeds: list[int]
    settings: list[Setting]
    episodes: int | None = None
    steps: int | None = None
    sets: tuple[str, ...] = ()
    takes: int = 10
    source: str = "grid"


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: where it lives and exactly how it is trained."""

    pattern: str
    setting: str
    seed: int
    midi: Path
    path: Path
    sets: tuple[str, ...]          # every override, the run length and seed included
    config: str | None = None      # a config file under the overrides
    takes: int = 10

    @property
    def key(self) -> str:
        return f"{self.pattern}/{self.setting}/seed-{self.seed}"


def _check_keys(data: Any, allowed: Sequence[str], where: str) -> dict:
    if not isinstance(data, dict):
        raise SweepError(f"{where} must be a mapping, got {data!r}")
    for key in data:
        if key not in allowed:
            near = difflib.get_close_matches(str(key), list(allowed), n=1, cutoff=0.5)
            hint = f"did you mean {near[0]!r}?" if near else f"valid keys: {', '.join(allowed)}"
            raise SweepError(f"{where}: unknown key {key!r}; {hint}")
    return data


def _int(value: Any, where: str, lo: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise SweepError(f"{where} must be an integer >= {lo}, got {value!r}")
    return value


def _sets(value: Any, where: str) -> tuple[str, ...]:
    if value is None:
        return ()
    if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
        raise SweepError(f"{where} must be a list of 'dotted.key=value' strings, got {value!r}")
    return tuple(value)


def _seeds(value: Any, where: str) -> list[int]:
    if isinstance(value, dict):
        _check_keys(value, SEED_KEYS, where)
        start, count = _int(value.get("from", 0), f"{where}.from"), _int(value.get("count"), f"{where}.count")
        return list(range(start, start + count))
    if isinstance(value, list):
        seeds = [_int(s, f"{where} entry") for s in value]
        if len(set(seeds)) != len(seeds):
            raise SweepError(f"{where} names a seed twice: {seeds}")
        return seeds
    raise SweepError(f"{where} must be a list of integers or {{from: N, count: M}}, got {value!r}")


def grid_from_dict(data: Any, base: str | Path = ".", source: str = "grid", default_name: str = "sweep") -> Grid:
    """A :class:`Grid` from plain data; pattern paths are taken relative to ``base``."""
    where = source
    data = _check_keys(data if data is not None else {}, GRID_KEYS, where)
    name = str(data.get("name") or default_name)
    if not _NAME.match(name):
        raise SweepError(f"{where}: name {name!r} must be letters, digits and _.+- (it names the sweep directory)")
    patterns = data.get("patterns") or []
    if not isinstance(patterns, list) or not all(isinstance(p, str) for p in patterns):
        raise SweepError(f"{where}: patterns must be a list of MIDI file paths, got {patterns!r}")
    paths = [Path(base) / p for p in patterns]
    stems = [p.stem for p in paths]
    if len(set(stems)) != len(stems):
        raise SweepError(f"{where}: two patterns share a file name ({', '.join(stems)}); runs are named by it")
    settings_data = data.get("settings") or {}
    if not isinstance(settings_data, dict):
        raise SweepError(f"{where}: settings must map names to {{intrinsic: ..., set: [...]}}, got {settings_data!r}")
    settings = []
    for sname, body in settings_data.items():
        swhere = f"{where}: setting {sname!r}"
        if not _NAME.match(str(sname)):
            raise SweepError(f"{swhere}: a setting name must be letters, digits and _.+-")
        body = _check_keys(body if body is not None else {}, SETTING_KEYS, swhere)
        intrinsic = body.get("intrinsic", False)
        if not isinstance(intrinsic, bool):
            raise SweepError(f"{swhere}: intrinsic must be true or false, got {intrinsic!r}")
        baseline = body.get("baseline")
        if baseline is not None and not isinstance(baseline, str):
            raise SweepError(f"{swhere}: baseline must be the name of another setting, got {baseline!r}")
        settings.append(Setting(str(sname), intrinsic, _sets(body.get("set"), f"{swhere}: set"), baseline))
    names = [s.name for s in settings]
    for s in settings:
        if s.baseline == s.name:
            raise SweepError(f"{where}: setting {s.name!r} names itself as its baseline")
        if s.baseline is not None and s.baseline not in names:
            near = difflib.get_close_matches(s.baseline, names, n=1, cutoff=0.5)
            hint = f"did you mean {near[0]!r}?" if near else f"settings: {', '.join(names)}"
            raise SweepError(f"{where}: setting {s.name!r}: baseline {s.baseline!r} is not a setting of the grid; {hint}")
    evaluate = _check_keys(data.get("evaluate") or {}, EVALUATE_KEYS, f"{where}: evaluate")
    grid = Grid(name=name, patterns=paths, seeds=_seeds(data.get("seeds", []), f"{where}: seeds"),
                settings=settings, sets=_sets(data.get("set"), f"{where}: set"),
                takes=_int(evaluate.get("takes", 10), f"{where}: evaluate.takes", 1), source=source)
    for key in ("episodes", "steps"):
        if data.get(key) is not None:
            setattr(grid, key, _int(data[key], f"{where}: {key}", 1))
    empty = [what for what, xs in (("patterns", grid.patterns), ("settings", grid.settings), ("seeds", grid.seeds))
             if not xs]
    if empty:
        raise SweepError(f"{where} is an empty grid: no {' and no '.join(empty)}")
    return grid


def baselines(names: Iterable[str], given: dict[str, str | None] | None = None) -> dict[str, str]:
    """Setting -> the setting it is compared with: the one ``given`` names, else
    :data:`DEFAULT_BASELINE` when there is such a setting (never itself)."""
    names, given = list(names), given or {}
    out = {}
    for name in names:
        base = given.get(name) or (DEFAULT_BASELINE if DEFAULT_BASELINE in names else None)
        if base is not None and base != name:
            out[name] = base
    return out


def load_grid(path: str | Path) -> Grid:
    """Read a grid file (patterns relative to the file's directory)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise SweepError(f"grid file {str(path)!r} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(f"cannot read grid file {str(path)!r}: {exc}") from None
    except yaml.YAMLError:
        raise SweepError(f"grid file {str(path)!r} is not valid YAML") from None
    return grid_from_dict(data, path.parent, source=f"grid {str(path)!r}", default_name=path.stem)


def plan(grid: Grid, out: str | Path, config: str | Path | None = None,
         overrides: Iterable[str] = ()) -> list[RunSpec]:
    """Every run of the grid, each checked: its config loads, its pattern plays, and a run
    already in ``out`` was made with the same config and pattern.  Nothing is created."""
    out = Path(out).resolve()
    extra = tuple(overrides)
    specs = []
    for setting in grid.settings:
        length = tuple(f"train.{k}={v}" for k, v in (("episodes", grid.episodes), ("steps", grid.steps)) if v is not None)
        common = (*grid.sets, *setting.sets, *extra, *length, f"train.intrinsic={json.dumps(setting.intrinsic)}")
        try:
            cfg = load_config(config, common)
        except ZRobError as exc:
            raise SweepError(f"{grid.source}: setting {setting.name!r}: {exc}") from None
        for midi in grid.patterns:
            if not midi.is_file():
                raise SweepError(f"{grid.source}: pattern {str(midi)!r} not found")
            load_midi(midi, cfg)
            for seed in grid.seeds:
                path = out / "runs" / midi.stem / setting.name / f"seed-{seed}"
                spec = RunSpec(midi.stem, setting.name, seed, midi.resolve(), path, (*common, f"seed={seed}"),
                               None if config is None else str(Path(config).resolve()), grid.takes)
                _check_existing(spec)
                specs.append(spec)
    return specs


def execution_order(specs: Sequence[RunSpec]) -> list[RunSpec]:
    """The runs in the order they are started: seed by seed, and within a seed pattern by
    pattern, every setting.  A sweep stopped part-way (a session that ends, a machine that
    is needed) then holds whole paired comparisons, every setting on the same first seeds,
    instead of every seed of the first settings and nothing of the last ones."""
    seeds = {s: i for i, s in enumerate(dict.fromkeys(x.seed for x in specs))}
    patterns = {p: i for i, p in enumerate(dict.fromkeys(x.pattern for x in specs))}
    settings = {n: i for i, n in enumerate(dict.fromkeys(x.setting for x in specs))}
    return sorted(specs, key=lambda x: (seeds[x.seed], patterns[x.pattern], settings[x.setting]))


def _flat(tree: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(tree, dict):
        out: dict[str, Any] = {}
        for k, v in tree.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix.rstrip("."): tree}


def _resolved_threshold(cfg):
    """``cfg`` with ``onsets.min_prob`` empty read as the threshold it stands for, the onset
    model's own: a run made before the threshold could be empty says 0.5, and a grid that pins
    that run's model by name (``onsets.model=shipped:1``) asks for the same detector."""
    from dataclasses import replace

    if cfg.onsets.method != "learned" or cfg.onsets.min_prob is not None:
        return cfg
    from .audio.onset_model import decision_threshold, model_for

    try:
        q = decision_threshold(cfg.onsets.min_prob, model_for(cfg.onsets.model))
    except ZRobError:
        return cfg  # a model file that is not there: compared as written
    return replace(cfg, onsets=replace(cfg.onsets, min_prob=q))


def _check_existing(spec: RunSpec) -> None:
    """A run directory already there must hold this very run (same config, same pattern)."""
    if run_state(spec.path) not in ("done", "resume"):
        return  # nothing there, or a half-made directory that is started afresh
    run = Run(spec.path)
    want = _flat(to_dict(_resolved_threshold(load_config(spec.config, spec.sets))))
    have = _flat(to_dict(_resolved_threshold(run.cfg)))
    diff = [k for k in want if want.get(k) != have.get(k)]
    if diff:
        k = diff[0]
        raise SweepError(f"{spec.key} in {str(spec.path.parents[3])!r} was made with {k}={have.get(k)!r}, "
                         f"the grid asks for {want[k]!r}; use another --out or remove that run")
    if run.midi.read_bytes() != spec.midi.read_bytes():
        raise SweepError(f"{spec.key} was made with another {spec.midi.name}; use another --out or remove that run")
    why = onset_model_mismatch(run.info, run.cfg)
    if why:
        raise SweepError(f"{spec.key} in {str(spec.path.parents[3])!r}: {why}; use another --out or remove that run")


# ------------------------------------------------------------------- one run


def run_state(path: Path) -> str:
    """``done``, ``resume`` (a checkpoint to continue from), ``fresh`` (start, removing what is there)."""
    try:
        info = json.loads((path / "run.json").read_text())
    except (OSError, ValueError):
        return "fresh"  # not there, or cut off by a kill while it was made
    if not all((path / f).exists() for f in ("config.yaml", "pattern.mid")):
        return "fresh"
    if info.get("status") == "done" and ((path / "policy.pt").exists() or kept(path)):
        return "done"
    return "resume" if (path / "checkpoint.pt").exists() else "fresh"


def kept(path: Path) -> bool:
    """A finished run kept without its large files (``train.KEPT_FILES`` only, e.g. a
    sweep's results in git): its outcome and curves are there, its policy is not."""
    return not (path / "policy.pt").exists() and all((path / f).exists() for f in (CURVES_FILE, "eval.json"))


def _write_json(path: Path, doc: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp, path)


def _cached(path: Path, takes: int) -> dict | None:
    """The run's ``eval.json`` if it was made with ``takes`` takes by this version of ``evaluate``."""
    from .outcome import EVAL_VERSION

    try:
        result = json.loads((path / "eval.json").read_text())
    except (OSError, ValueError):
        return None
    ok = isinstance(result, dict) and result.get("takes") == takes and result.get("version") == EVAL_VERSION
    return result if ok else None


def run_outcome(path: Path, takes: int, replay: bool = False) -> dict:
    """The run's ``eval.json``; made by playing its final policy if missing, made with
    another number of takes or by an older ``evaluate`` (its ``version``), or ``replay``."""
    from .outcome import evaluate

    result = None if replay else _cached(path, takes)
    if result is not None:
        return {**result, "path": str(path)}  # the directory may have moved since
    if kept(path):
        raise SweepError(f"{str(path)!r} was kept without its policy.pt, so its outcome cannot be made again "
                         f"({'--replay' if replay else f'its eval.json is not of {takes} takes by this evaluate'}); "
                         "run it again, or report it with the version that made it")
    result = evaluate(Run(path), takes)
    Run(path).write_curves()  # before eval.json, which marks the run evaluated
    _write_json(path / "eval.json", result)
    return result


def _evaluated(path: Path, takes: int) -> bool:
    return _cached(path, takes) is not None


def execute(spec: RunSpec) -> dict:
    """Train (or resume, or skip) one run and evaluate it; what a Ray task does."""
    t0 = time.perf_counter()
    state = run_state(spec.path)
    if state == "resume":
        train(resume=spec.path, quiet=True)
    elif state == "fresh":
        if spec.path.exists():
            shutil.rmtree(spec.path)
        train(midi=spec.midi, config=spec.config, overrides=spec.sets, quiet=True, run_dir=spec.path)
    run_outcome(spec.path, spec.takes)
    return {"run": spec.key, "was": state, "seconds": time.perf_counter() - t0}


def tasks(todo: Sequence[RunSpec], capacity: int, group_seeds: int = GROUP_SEEDS) -> list[list[RunSpec]]:
    """The runs to do (in :func:`execution_order`) as tasks: the seeds of one (pattern,
    setting) together, at most ``group_seeds`` a task and few enough a task that the
    ``capacity`` CPUs all get one when there are runs enough.  The tasks keep the runs'
    order: a group starts where its first seed would have started alone."""
    size = max(1, min(group_seeds, math.ceil(len(todo) / max(capacity, 1))))
    open_chunk: dict[tuple[str, str], list[RunSpec]] = {}
    out: list[list[RunSpec]] = []
    for spec in todo:
        key = (spec.pattern, spec.setting)
        chunk = open_chunk.get(key)
        if chunk is None or len(chunk) == size:
            chunk = open_chunk[key] = []
            out.append(chunk)
        chunk.append(spec)
    return out


def execute_group(specs: Sequence[RunSpec]) -> list[dict]:
    """Train (or resume, or skip) the runs of one task together and evaluate each; what a
    Ray task does.  One summary per run; a run that failed has its reason in ``error``
    (the others of its group go on)."""
    from .group import Seat, train_group

    t0 = time.perf_counter()
    if len(specs) == 1:
        try:
            return [{**execute(specs[0]), "error": None}]
        except Exception as exc:  # noqa: BLE001 - reported as this run's failure
            return [{"run": specs[0].key, "was": "?", "seconds": time.perf_counter() - t0, "error": _reason(exc)}]
    states = {s.key: run_state(s.path) for s in specs}
    errors: dict[str, str] = {}
    seats, trained = [], []
    for spec in specs:
        state = states[spec.key]
        if state == "done":
            continue
        try:
            if state == "fresh" and spec.path.exists():
                shutil.rmtree(spec.path)
        except OSError as exc:
            errors[spec.key] = _reason(exc)
            continue
        seats.append(Seat(spec.path) if state == "resume" else Seat(spec.path, spec.midi, spec.config, spec.sets))
        trained.append(spec)
    for spec, result in zip(trained, train_group(seats)):
        if isinstance(result, BaseException):
            errors[spec.key] = _reason(result)
    out = []
    for spec in specs:
        if spec.key not in errors:
            try:
                run_outcome(spec.path, spec.takes)
            except Exception as exc:  # noqa: BLE001 - reported as this run's failure
                errors[spec.key] = _reason(exc)
        out.append({"run": spec.key, "was": states[spec.key], "error": errors.get(spec.key),
                    "seconds": (time.perf_counter() - t0) / len(specs)})
    return out


# ------------------------------------------------------------------ on Ray


@dataclass
class SweepResult:
    """What a sweep did: runs found finished, runs it finished, runs that failed (key, reason)."""

    out: Path
    runs: int
    skipped: list[str] = field(default_factory=list)
    finished: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    report: list[Path] = field(default_factory=list)


def _ray(local: bool):
    """Import Ray; for a local cluster, one on the loopback interface only.

    Ray binds a single-machine cluster to the host's network address unless told
    otherwise (the variable's name is historical: it applies on Linux too).  Usage
    statistics stay off unless the user turned them on.
    """
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    if local and "ray" not in sys.modules:
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import ray
    except ImportError:
        raise SweepError(INSTALL_HINT) from None
    return ray


def _reachable(address: str) -> None:
    """A ``host:port`` cluster address must answer before Ray is asked (it would retry for minutes)."""
    import socket

    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return  # "auto", "ray://...": Ray's own forms
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=5).close()
    except OSError as exc:
        raise SweepError(f"no Ray cluster answers at {address!r}: {exc.strerror or exc}") from None


def _init_ray(ray, address: str | None, num_cpus: int | None) -> None:
    quiet = dict(logging_level=logging.ERROR, log_to_driver=False)
    try:
        if address:
            _reachable(address)
            ray.init(address=address, **quiet)
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False, object_store_memory=100 * 2**20, **quiet)
    except SweepError:
        raise
    except Exception as exc:  # noqa: BLE001 - Ray raises many types; the reason is what matters
        where = f"at {address!r}" if address else "locally"
        raise SweepError(f"cannot start Ray {where}: {_reason(exc)}") from None


def _reason(exc: BaseException) -> str:
    """One line: the task's own exception (Ray wraps it) and the first line of its message."""
    cause = getattr(exc, "cause", None)
    if isinstance(cause, BaseException):
        exc = cause
    lines = [x.strip() for x in str(exc).splitlines() if x.strip()]
    return f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__


def _steps_done(spec: RunSpec) -> int:
    try:
        return int(json.loads((spec.path / "run.json").read_text()).get("steps_done", 0))
    except (OSError, ValueError):
        return 0


def _steps_total(spec: RunSpec) -> int:
    cfg = load_config(spec.config, spec.sets)
    return cfg.train.episodes * cfg.train.steps


def write_manifest(grid: Grid, specs: list[RunSpec], out: Path) -> None:
    """``OUT/sweep.json``: the grid as run, so that ``--report`` knows the evaluation and
    the comparisons (each setting's baseline, resolved)."""
    base = baselines([s.name for s in grid.settings], {s.name: s.baseline for s in grid.settings})
    _write_json(out / "sweep.json", {
        "name": grid.name, "source": grid.source, "takes": grid.takes,
        "patterns": [str(p.resolve()) for p in grid.patterns], "seeds": grid.seeds,
        "settings": {s.name: {"intrinsic": s.intrinsic, "set": list(s.sets), "baseline": base.get(s.name)}
                     for s in grid.settings},
        "runs": [{"run": s.key, "path": str(s.path.relative_to(out)), "set": list(s.sets)} for s in specs]})


def run_sweep(grid: Grid, out: str | Path | None = None, address: str | None = None, cpus_per_run: float = 1,
              max_concurrent: int | None = None, num_cpus: int | None = None, quiet: bool = False,
              config: str | Path | None = None, overrides: Iterable[str] = (), report_at_end: bool = True,
              log=sys.stderr, group_seeds: int = GROUP_SEEDS) -> SweepResult:
    """Run every run of ``grid`` that is not finished, on Ray; then the report.

    ``address``: an existing Ray cluster (default: a local one on ``num_cpus`` cores, all
    by default); ``cpus_per_run``: the CPUs each task reserves; ``max_concurrent``: at
    most this many tasks at once; ``group_seeds``: at most this many seeds of one
    (pattern, setting) in one task, trained together (:func:`tasks`; 1: a task per run).
    A failed run is reported on ``log`` and the rest go on.
    """
    from tqdm import tqdm

    out = Path(out if out is not None else Path("sweeps") / grid.name).resolve()
    if cpus_per_run <= 0:
        raise SweepError(f"--cpus-per-run must be positive, got {cpus_per_run}")
    if max_concurrent is not None and max_concurrent < 1:
        raise SweepError(f"--max-concurrent must be at least 1, got {max_concurrent}")
    if group_seeds < 1:
        raise SweepError(f"--group-seeds must be at least 1, got {group_seeds}")
    specs = plan(grid, out, config, overrides)   # everything checked before anything starts
    ray = _ray(local=not address)
    result = SweepResult(out, len(specs))
    todo = []
    for s in execution_order(specs):
        if run_state(s.path) == "done" and _evaluated(s.path, s.takes):
            result.skipped.append(s.key)
        else:
            todo.append(s)
    totals = {s.key: _steps_total(s) for s in specs}
    if todo:
        _init_ray(ray, address, num_cpus)   # nothing is written if Ray cannot start
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_manifest(grid, specs, out)
        if todo:
            _drive(ray, todo, totals, result, cpus_per_run, max_concurrent, quiet, log, tqdm, grid.name,
                   group_seeds)
    finally:
        if todo:
            ray.shutdown()
    if report_at_end:
        from .sweep_report import report

        result.report = report(out)
    return result


def _drive(ray, todo: list[RunSpec], totals: dict[str, int], result: SweepResult, cpus_per_run: float,
           max_concurrent: int | None, quiet: bool, log, tqdm, name: str, group_seeds: int = GROUP_SEEDS) -> None:
    task = ray.remote(num_cpus=cpus_per_run, max_retries=1)(execute_group)
    capacity = max(1, int(ray.cluster_resources().get("CPU", 1) // cpus_per_run))
    limit = max_concurrent or capacity
    pending, inflight = tasks(todo, min(limit, capacity), group_seeds), {}
    base = sum(totals.values()) - sum(totals[s.key] for s in todo)  # steps of the runs already finished
    start = {s.key: _steps_done(s) for s in todo}
    tty = getattr(log, "isatty", lambda: False)()
    bar = tqdm(total=sum(totals.values()), initial=base + sum(start.values()), disable=quiet, file=log,
               unit="take", dynamic_ncols=True, desc=f"sweep {name}", mininterval=0.5 if tty else 30.0)
    finished: set[str] = set()

    def status() -> None:
        steps = base + sum(totals[s.key] if s.key in finished else _steps_done(s) for s in todo)
        bar.update(steps - bar.n)
        bar.set_postfix_str(f"runs done {len(result.skipped) + len(result.finished)}/{result.runs}, "
                            f"running {sum(map(len, inflight.values()))}, failed {len(result.failed)}", refresh=False)

    try:
        while pending or inflight:
            while pending and len(inflight) < limit:
                chunk = pending.pop(0)
                inflight[task.remote(chunk)] = chunk
            status()
            ready, _ = ray.wait(list(inflight), num_returns=1, timeout=1.0)
            for ref in ready:
                chunk = inflight.pop(ref)
                try:
                    summaries = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - a failed task is reported, the sweep goes on
                    summaries = [{"run": spec.key, "error": _reason(exc)} for spec in chunk]
                for summary in summaries:
                    key, reason = summary["run"], summary["error"]
                    if reason is not None:
                        result.failed.append((key, reason))
                        bar.write(f"run {key} failed: {reason}", file=log)
                        continue
                    finished.add(key)
                    result.finished.append(key)
                    result.seconds[key] = summary["seconds"]
        status()
    except KeyboardInterrupt:
        bar.write("sweep interrupted: the same command continues it (each run from its last checkpoint)",
                  file=log)
        raise
    finally:
        bar.close()
