"""Fit the simulator's free parameters to a rig's recorded takes (``zrob identify``).

    zrob identify RUN [RUN ...] --out fitted.yaml

Every recorded take (``zrob_imrl.data``) keeps the plan that was commanded (its strokes)
and the onsets detected in what the microphone heard, in pattern time.  For a candidate
set of parameters each take's plan is simulated (``zrob_imrl.sim.arm``) and its hits
compared with the detected onsets, one to one by time:

    predicted onset  = hit time + latency - the audio.latency the take was aligned with
    predicted strength = g_arm * (v / v_ref) ** exponent        (v: the hit's speed)

The cost per take is the squared timing error of each matched onset over ``SIGMA_T``
plus the squared log-strength error over ``SIGMA_S``, and a fixed ``MISS`` for every
detected onset without a predicted hit and every stroke's loud first hit without an onset
(a rebound may go unheard: within ``onsets.min_gap`` of the hit, or in its tail).
``g_arm`` (the arm's loudness as the detector reports it) is solved in closed form for
each candidate; the contact stiffness, which hardly moves an onset, has a weak prior (a
factor of 2 either way, one standard deviation) about the config's value; the rest (per arm ``k``, ``c``, ``phi_rest``; the drum's ``height`` and
``k_c``; the latency) by CMA-ES (``cma``), from several starts, the starts in parallel
processes.  The parameters' uncertainty is their spread over the starts.

Measured joint angles of hardware takes are the motor's own angle, which the model
imposes (the commanded first joint): they say nothing about the passive gripper and
are not used (``docs/sim2real.md``).

The result is a config overlay with only the fitted keys, each with a comment saying
where its value came from; it is written whole or not at all (``fsio.atomic_file``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from .config import Config, config_from_dict, to_dict
from .data import read_takes
from .errors import ZRobError
from .reward import match_times
from .trajectory import Stroke, make_plan

#: timing error (s) that costs 1; strength error (natural log) that costs 1
SIGMA_T, SIGMA_S = 0.002, 0.25
#: farthest a detected onset may lie from a predicted hit and still be its onset (s)
MATCH = 0.03
#: cost of an onset without a hit, or a loud hit without an onset: a match at MATCH
MISS = (MATCH / SIGMA_T) ** 2
#: a stroke's first hit quieter than this fraction of the take's loudest need not be heard
QUIET = 0.15

#: the free parameters in CMA's unit space: (name, how the unit maps onto the value, scale)
#: ``log``: value = start * exp(scale * x); ``add``: value = start + scale * x
ARM_FREE = (("k", "log", 0.3), ("c", "log", 0.5), ("phi_rest", "add", 0.1))
SHARED_FREE = (("height", "add", 0.01), ("k_c", "log", 0.7), ("latency", "add", 0.005))
BOUND = 3.0
UNITS = {"k": "N*m/rad", "c": "N*m*s/rad", "phi_rest": "rad", "height": "m", "k_c": "N/m^n",
         "latency": "s", "gain": ""}


class IdentifyError(ZRobError):
    """The takes cannot be fitted: none recorded, rigs mixed, or the fit did not converge."""


# ------------------------------------------------------------------------ the data


@dataclass
class TakeData:
    """What one recorded take gives the fit: its plan and what was heard."""

    run: str
    episode: int
    step: int
    strokes: tuple[Stroke, ...]
    onsets: np.ndarray          # pattern time (s), as recorded
    strengths: np.ndarray
    latency: float              # the audio.latency the take was aligned with
    window: float = 1.5         # its run's pattern.window and audio.pre_roll (s): what was simulated
    pre_roll: float = 0.3

    @property
    def name(self) -> str:
        return f"{Path(self.run).name} e{self.episode:04d}_s{self.step:03d}"


def rig_identity(cfg: Config) -> dict:
    """What names the physical rig a run was recorded on (takes of two rigs cannot be fitted
    together): the rig kind, its arms and what addresses it."""
    ident: dict = {"rig": cfg.rig, "arms": cfg.arm_names}
    if cfg.rig == "standin":
        ident["standin"] = to_dict(cfg.standin)
    elif cfg.rig == "can":
        ident["can"] = [(m.arm, m.id) for m in cfg.robot.can.motors]
        ident["channel"] = (cfg.robot.can.interface, cfg.robot.can.channel)
    elif cfg.rig == "serial":
        ident["port"] = cfg.robot.serial.port
    else:  # the simulated rig is its parameters
        ident["physics"] = [to_dict(a.physics) for a in cfg.arms] + [to_dict(cfg.drum), to_dict(cfg.acoustics)]
        ident["gains"] = [a.gain for a in cfg.arms]
    return ident


def _run_config(path: Path) -> Config:
    import yaml

    from .fsio import read_text

    f = path / "config.yaml"
    if not f.is_file():
        raise IdentifyError(f"{str(path)!r} is not a run directory (no config.yaml)")
    try:
        return config_from_dict(yaml.safe_load(read_text(f)) or {})
    except yaml.YAMLError:
        raise IdentifyError(f"{str(f)!r} is not valid YAML") from None


def load_takes(runs: Sequence[str | Path]) -> tuple[Config, list[TakeData]]:
    """The recorded takes of ``runs`` (one rig) and the first run's config."""
    if not runs:
        raise IdentifyError("give at least one run directory")
    cfg0, ident0, out = None, None, []
    for r in runs:
        path = Path(r)
        if not path.is_dir():
            raise IdentifyError(f"run directory {str(path)!r} not found")
        cfg = _run_config(path)
        ident = rig_identity(cfg)
        if ident0 is None:
            cfg0, ident0 = cfg, ident
        elif ident != ident0:
            raise IdentifyError(f"{str(path)!r} was recorded on another rig than {str(runs[0])!r} "
                                f"(rig {cfg.rig} vs {cfg0.rig}, {_difference(ident, ident0)}); fit one rig at a time")
        table = read_takes(path)
        if table.num_rows == 0:
            raise IdentifyError(f"{str(path)!r} has no recorded takes (was it trained with train.record: false?)")
        for row in table.to_pylist():
            if not row.get("strokes"):
                continue
            strokes = tuple(Stroke(s["arm"], s["time"], s["f"], s["A"], s["B"], s["velocity"] or 100)
                            for s in row["strokes"])
            out.append(TakeData(str(path), int(row["episode"]), int(row["step"]), strokes,
                                np.asarray(row["onset_times"] or [], float),
                                np.asarray(row["onset_strengths"] or [], float), float(row["latency"]),
                                cfg.pattern.window, cfg.audio.pre_roll))
    if not out:
        raise IdentifyError("the runs' takes have no recorded plans (strokes) to simulate")
    return cfg0, out


def _difference(a: dict, b: dict) -> str:
    keys = [k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
    return "differs in " + ", ".join(keys)


# ------------------------------------------------------------------------ the model


@dataclass
class Candidate:
    """One set of the simulator's free parameters."""

    arms: dict[str, dict]        # arm -> {k, c, phi_rest}
    height: float
    k_c: float
    latency: float

    def values(self) -> dict[str, float]:
        out = {f"{name}.{arm}": v for arm, d in self.arms.items() for name, v in d.items()}
        out.update(height=self.height, k_c=self.k_c, latency=self.latency)
        return out


class Model:
    """Maps CMA's unit vector onto parameters and scores it against the takes."""

    def __init__(self, cfg: Config, takes: list[TakeData]) -> None:
        self.cfg, self.takes = cfg, takes
        self.arms = cfg.arm_names
        self.dim = len(ARM_FREE) * len(self.arms) + len(SHARED_FREE)
        self.k_c_index = len(ARM_FREE) * len(self.arms) + [n for n, _, _ in SHARED_FREE].index("k_c")

    def names(self) -> list[str]:
        return [f"{n}.{a}" for a in self.arms for n, _, _ in ARM_FREE] + [n for n, _, _ in SHARED_FREE]

    def candidate(self, x: Sequence[float]) -> Candidate:
        x = np.clip(np.asarray(x, float), -BOUND, BOUND)
        i, arms = 0, {}
        for a in self.cfg.arms:
            d = {}
            for name, kind, scale in ARM_FREE:
                start = getattr(a.physics, name)
                d[name] = start * math.exp(scale * x[i]) if kind == "log" else start + scale * x[i]
                i += 1
            arms[a.name] = d
        shared = {}
        start = {"height": self.cfg.drum.height, "k_c": self.cfg.drum.k_c, "latency": self.cfg.acoustics.latency}
        for name, kind, scale in SHARED_FREE:
            shared[name] = start[name] * math.exp(scale * x[i]) if kind == "log" else start[name] + scale * x[i]
            i += 1
        return Candidate(arms, **shared)

    def simulate(self, cand: Candidate, take: TakeData):
        """Predicted onsets of ``take``: (times as recorded would be, arm index, speed)."""
        from .sim.arm import Hit, simulate_arm

        cfg = self.cfg
        drum = replace(cfg.drum, height=cand.height, k_c=cand.k_c)
        hold = {a.name: a.B + float(np.mean(a.A_range)) for a in cfg.arms}
        plan = make_plan(take.window, self.arms, take.strokes, hold)
        start, window = -take.pre_roll, take.window
        hits = []
        for a in cfg.arms:
            mine = plan.arm_strokes(a.name)
            if not mine:  # an arm that holds far above the head never hits it
                continue
            # as the rig simulates it, but only until the arm is back at the top and still
            end = min(window, max(s.end for s in mine) + cfg.sim.tail)
            if end <= start:
                continue
            tr = simulate_arm(plan, a.name, replace(a.physics, **cand.arms[a.name]), drum, cfg.sim,
                              t_start=start, t_end=end)
            hits += [Hit(float(t), a.name, float(v)) for t, v in tr.hits]
        hits.sort(key=lambda h: (h.time, h.arm))
        times = np.array([h.time for h in hits]) + cand.latency - take.latency
        which = np.array([self.arms.index(h.arm) for h in hits], int)
        speed = np.array([h.velocity for h in hits])
        first = _first_hits(hits, take.strokes)
        keep = _audible(times, self.cfg.onsets.min_gap)   # a buzz within min_gap is one onset
        return times[keep], which[keep], speed[keep], first[keep]

    def evaluate(self, x: Sequence[float], detail: bool = False):
        """Mean cost per take (and, with ``detail``, per-take residuals and the gains)."""
        from .errors import SimError

        cand = self.candidate(x)
        e = self.cfg.acoustics.exponent
        v_ref = self.cfg.acoustics.v_ref
        per = []
        try:
            for take in self.takes:
                t, w, v, first = self.simulate(cand, take)
                per.append((take, t, w, (np.maximum(v, 1e-6) / v_ref) ** e, first, _match(t, take.onsets)))
        except SimError:
            return (math.inf, None) if detail else 1e9
        # the loudness of each arm as the detector reports it: closed form in the log domain
        logs: list[list[float]] = [[] for _ in self.arms]
        for take, t, w, u, first, (pi, oi) in per:
            ok = take.strengths[oi] > 0
            for j, k in zip(pi[ok], oi[ok]):
                logs[w[j]].append(math.log(take.strengths[k]) - math.log(u[j]))
        log_g = np.array([float(np.median(x)) if x else 0.0 for x in logs])
        total, rows = 0.0, []
        for take, t, w, u, first, (pi, oi) in per:
            dt = take.onsets[oi] - t[pi]
            pred_s = np.exp(log_g[w]) * u
            ds = np.log(np.maximum(take.strengths[oi], 1e-9)) - np.log(pred_s[pi])
            must = first & (pred_s >= QUIET * pred_s.max()) if len(pred_s) else np.zeros(0, bool)
            unheard = int(must.sum() - must[pi].sum())
            extra = len(take.onsets) - len(oi)
            c = float(np.sum(np.minimum((dt / SIGMA_T) ** 2, MISS)) + np.sum(np.minimum((ds / SIGMA_S) ** 2, MISS))
                      + MISS * (unheard + extra))
            total += c
            if detail:
                rows.append({"take": take.name, "onsets": len(take.onsets), "matched": len(oi), "extra": extra,
                             "unheard": unheard, "cost": c,
                             "timing_rms_ms": float(1e3 * np.sqrt(np.mean(dt ** 2))) if len(dt) else math.nan,
                             "strength_rms_db": float(20 / math.log(10) * np.sqrt(np.mean(ds ** 2))) if len(ds) else math.nan})
        # the contact stiffness hardly moves an onset (docs/sim2real.md): a weak prior, unit SD
        # (a factor of exp(0.7) = 2) about the config's value, keeps it from drifting off
        total += float(np.clip(x[self.k_c_index], -BOUND, BOUND)) ** 2
        mean = total / len(self.takes)
        if not detail:
            return mean
        return mean, {"rows": rows, "log_g": dict(zip(self.arms, log_g.tolist())), "candidate": cand}


def _first_hits(hits, strokes) -> np.ndarray:
    """True for a stroke's first hit (a stroke start lies between it and its arm's previous
    hit): that one must be heard; a rebound may be too quiet or too close to be detected."""
    out = np.zeros(len(hits), bool)
    starts: dict[str, list[float]] = {}
    for s in strokes:
        starts.setdefault(s.arm, []).append(s.start)
    last: dict[str, float] = {}
    for i, h in enumerate(hits):
        prev = last.get(h.arm, -math.inf)
        out[i] = any(prev < t0 <= h.time for t0 in starts.get(h.arm, ()))
        last[h.arm] = h.time
    return out


def _audible(times: np.ndarray, gap: float) -> np.ndarray:
    """Hits that start an onset: not within ``gap`` after an earlier kept hit (any arm)."""
    order = np.argsort(times, kind="stable")
    keep = np.zeros(len(times), bool)
    last = -math.inf
    for i in order:
        if times[i] - last >= gap:
            keep[i] = True
            last = times[i]
    return keep


def _match(pred: np.ndarray, obs: np.ndarray, window: float = MATCH) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one pairs (predicted index, observed index) within ``window``: the reward's
    matching (``reward.match_times``: the most pairs, then the least total |dt|)."""
    pairs = match_times(pred, obs, window).pairs
    return np.array([p for p, _ in pairs], int), np.array([o for _, o in pairs], int)


# ------------------------------------------------------------------------ fitting


@dataclass
class Restart:
    seed: int
    x: list[float]
    cost: float
    evaluations: int
    stop: str


@dataclass
class Fit:
    """The best fit, every restart, the per-take residuals and the overlay's values."""

    cfg: Config
    runs: list[str]
    takes: int
    names: list[str]
    restarts: list[Restart]
    best: Restart
    values: dict[str, float]                 # fitted value per free parameter (and gain.<arm>)
    spread: dict[str, float]                 # SD over the restarts
    residuals: list[dict] = field(default_factory=list)
    matched: float = 0.0                     # fraction of detected onsets matched
    timing_rms_ms: float = math.nan

    @property
    def converged(self) -> bool:
        return self.matched >= 0.9 and self.timing_rms_ms <= 5.0

    def to_dict(self) -> dict:
        return {"runs": self.runs, "takes": self.takes, "converged": self.converged,
                "matched": self.matched, "timing_rms_ms": self.timing_rms_ms,
                "values": self.values, "spread": self.spread, "cost": self.best.cost,
                "restarts": [r.__dict__ for r in self.restarts], "residuals": self.residuals}


_MODEL: Model | None = None


def _init(model: Model) -> None:
    global _MODEL
    _MODEL = model


def _one_restart(args: tuple[int, int, int, float, bool]) -> Restart:
    """One CMA-ES run from a seeded start (in a worker process, or here)."""
    import cma

    seed, evals, popsize, sigma0, verbose = args
    model = _MODEL
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-1.0, 1.0, model.dim) if seed else np.zeros(model.dim)
    es = cma.CMAEvolutionStrategy(x0, sigma0, {"bounds": [-BOUND, BOUND], "popsize": popsize, "maxfevals": evals,
                                               "seed": seed + 1, "verbose": -9, "tolfun": 1e-3, "tolx": 1e-3})
    gen = 0
    while not es.stop():
        xs = es.ask()
        es.tell(xs, [model.evaluate(x) for x in xs])
        gen += 1
        if verbose and gen % 10 == 0:
            print(f"  restart {seed}: {es.countevals} evaluations, cost {es.result.fbest:.3f}", flush=True)
    stop = ", ".join(f"{k}" for k in es.stop())
    return Restart(seed, [float(v) for v in es.result.xbest], float(es.result.fbest), int(es.countevals), stop)


def detector_scale(cfg: Config) -> float:
    """Strength the onset detector reports per unit of rendered amplitude, for the
    config's own simulated microphone (to turn a fitted loudness into ``arms[].gain``)."""
    from .audio.onsets import detect_onsets
    from .sim.acoustics import render

    times = np.array([0.1, 0.4, 0.7, 1.0])
    amp = np.array([0.1, 0.2, 0.3, 0.4])
    a = cfg.acoustics
    v = a.v_ref * (amp / a.gain) ** (1.0 / a.exponent)
    audio = render(np.c_[times, v], 1.3, sr=cfg.audio.sr, params=replace(a, latency=0.0), seed=7)
    on = detect_onsets(audio, cfg.audio.sr, cfg)
    ratios = [s / amp[np.argmin(np.abs(times - t))] for t, s in zip(on.times, on.strengths)
              if np.min(np.abs(times - t)) < 0.01]
    if not ratios:
        raise IdentifyError("the simulated microphone's hits are not detected: cannot relate strengths to gain")
    return float(np.median(ratios))


def identify(runs: Sequence[str | Path], restarts: int = 4, evals: int = 600, popsize: int = 10,
             processes: int | None = None, seed: int = 0,
             progress: Callable[[str], None] | None = print) -> Fit:
    """Fit the simulator to the recorded takes of ``runs`` (one rig); see the module doc."""
    if restarts < 1 or evals < 1 or popsize < 2:
        raise IdentifyError(f"need --restarts >= 1 and --evals >= 1, got {restarts} and {evals}")
    try:
        import cma  # noqa: F401 - a declared dependency; say so plainly where it is missing
    except ImportError:
        from .errors import NotAvailableError

        raise NotAvailableError("zrob identify needs the cma package (pip install cma)") from None
    cfg, takes = load_takes(runs)
    model = Model(cfg, takes)
    say = progress or (lambda s: None)
    processes = max(1, min(restarts, processes or os.cpu_count() or 1))
    say(f"fitting {model.dim} parameters to {len(takes)} takes of {len(runs)} run(s): "
        f"{restarts} restarts of CMA-ES, at most {evals} evaluations each, {processes} process(es)")
    jobs = [(seed + i, evals, popsize, 0.8, progress is not None) for i in range(restarts)]
    if processes == 1:
        _init(model)
        done = []
        for j in jobs:
            done.append(_one_restart(j))
            say(f"restart {j[0]}: cost {done[-1].cost:.3f} after {done[-1].evaluations} evaluations")
    else:
        import multiprocessing as mp

        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
        with ctx.Pool(processes, initializer=_init, initargs=(model,)) as pool:
            done = []
            for r in pool.imap_unordered(_one_restart, jobs):
                done.append(r)
                say(f"restart {r.seed}: cost {r.cost:.3f} after {r.evaluations} evaluations")
        done.sort(key=lambda r: r.seed)
    best = min(done, key=lambda r: r.cost)
    if not math.isfinite(best.cost):
        raise IdentifyError("no restart found parameters the simulator can run")
    scale = detector_scale(cfg)

    def fitted(d: dict) -> dict[str, float]:   # the free parameters and each arm's gain
        vals = d["candidate"].values()
        vals.update({f"gain.{a}": math.exp(g) / (scale * cfg.acoustics.gain) for a, g in d["log_g"].items()})
        return vals

    details = {r.seed: model.evaluate(r.x, detail=True)[1] for r in done if math.isfinite(r.cost)}
    det = details[best.seed]
    values = fitted(det)
    per_restart = [fitted(d) for d in details.values() if d is not None]
    spread = {k: float(np.std([v[k] for v in per_restart], ddof=1)) if len(per_restart) > 1 else math.nan
              for k in values}
    rows = det["rows"]
    n_on = sum(r["onsets"] for r in rows)
    n_m = sum(r["matched"] for r in rows)
    sq = [r["timing_rms_ms"] ** 2 * r["matched"] for r in rows if r["matched"]]
    return Fit(cfg, [str(r) for r in runs], len(takes), model.names(), done, best, values, spread, rows,
               matched=n_m / n_on if n_on else 0.0,
               timing_rms_ms=float(math.sqrt(sum(sq) / n_m)) if n_m else math.nan)


# ------------------------------------------------------------------------ the overlay


def overlay_text(fit: Fit) -> str:
    """The config overlay: only the fitted keys, each with where its value came from."""
    cfg = fit.cfg
    when = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    runs = ", ".join(fit.runs)
    n = len(fit.restarts)

    def line(indent: str, key: str, name: str, was: float) -> str:
        v, sd = fit.values[name], fit.spread[name]
        pm = f" +- {sd:.3g}" if math.isfinite(sd) else ""
        unit = f" {UNITS[name.split('.')[0]]}".rstrip()
        return f"{indent}{key}: {v:.6g}  # fitted{pm}{unit} (SD over {n} restarts); the run's config had {was:.6g}"

    out = [f"# zrob identify, {when}: the simulator fitted to {fit.takes} recorded takes of {runs}",
           f"# (rig {cfg.rig}); CMA-ES, best of {n} restarts, cost {fit.best.cost:.3g} per take, "
           f"{100 * fit.matched:.0f} % of the onsets matched, timing RMS {fit.timing_rms_ms:.2f} ms.",
           "# Only the fitted keys: load it over the rig's config, e.g. --config fitted.yaml",
           "arms:"]
    for a in cfg.arms:
        out += [f"  - name: {a.name}", line("    ", "gain", f"gain.{a.name}", a.gain), "    physics:"]
        out += [line("      ", key, f"{key}.{a.name}", getattr(a.physics, key)) for key, _, _ in ARM_FREE]
    out += ["drum:", line("  ", "height", "height", cfg.drum.height), line("  ", "k_c", "k_c", cfg.drum.k_c),
            "acoustics:", line("  ", "latency", "latency", cfg.acoustics.latency),
            "audio:",
            f"  latency: {fit.values['latency']:.6g}  # the simulated rig aligns its takes with its own "
            "acoustic latency (= acoustics.latency above)"]
    return "\n".join(out) + "\n"


def write_overlay(fit: Fit, path: str | Path) -> Path:
    """Write the overlay whole or not at all; the result loads as a config (checked first)."""
    import yaml

    from .fsio import atomic_file

    text = overlay_text(fit)
    config_from_dict(yaml.safe_load(text))   # never leave behind an overlay that does not load
    path = Path(path)
    with atomic_file(path) as f:
        f.write(text.encode())
    return path


def residual_table(fit: Fit) -> Iterable[str]:
    """Lines of the per-take residuals and the parameters, for the console."""
    w = max([4] + [len(r["take"]) for r in fit.residuals])
    yield f"{'take':<{w}} {'onsets':>6} {'matched':>7} {'extra':>5} {'unheard':>7} {'timing ms':>9} {'strength dB':>11}"
    for r in fit.residuals:
        yield (f"{r['take']:<{w}} {r['onsets']:6d} {r['matched']:7d} {r['extra']:5d} {r['unheard']:7d} "
               f"{r['timing_rms_ms']:9.2f} {r['strength_rms_db']:11.2f}")
    yield (f"all {fit.takes} takes: {100 * fit.matched:.1f} % of the onsets matched, timing RMS "
           f"{fit.timing_rms_ms:.2f} ms, cost {fit.best.cost:.3f} per take")
    yield f"{'parameter':<18} {'fitted':>12} {'+- SD':>10}  unit"
    for k, v in fit.values.items():
        sd = fit.spread[k]
        sd_text = f"{sd:10.3g}" if math.isfinite(sd) else f"{'n/a':>10}"   # one restart: no spread
        yield f"{k:<18} {v:12.6g} {sd_text}  {UNITS[k.split('.')[0]]}"


__all__ = ["Fit", "IdentifyError", "Model", "TakeData", "identify", "load_takes", "overlay_text",
           "residual_table", "rig_identity", "write_overlay", "detector_scale"]
