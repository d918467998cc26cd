"""How a finished run turned out: its learning curve and how its final policy plays.

``evaluate(run, takes)`` reads the episodic reward from ``metrics.jsonl`` and plays the
final policy ``takes`` times on the run's own rig, then measures each take against the
MIDI notes (docs/experiments.md, "What is measured per run"):

- episodic reward (sum of r over an episode) over the first and the last 10 episodes,
  and the same for r_ext;
- the detected onsets matched one-to-one to the notes at the reward's window
  (``reward.window``, +-50 ms by default): precision, recall, F1, extra strokes;
- the notes with a double or triple stroke counted two ways: from the detected onsets
  (:func:`detected_rebounds`) and, on the simulated rig only, from the simulator's own
  hits per arm (:func:`hit_rebounds`, ground truth);
- whether the run is a *double-stroke run*: double/triple strokes (detected) on
  >= 20 % of the notes while recall stays >= 0.9.

Per run every number is the mean over its takes.  The sweep report (``zrob sweep``) and
``benchmarks/reproduce_paper.py`` use it; the report keeps it in ``RUN/eval.json``,
stamped with :data:`EVAL_VERSION` so that a cache made by older code is made again.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .train import Run, RunError

#: the first takes of ``evaluate`` kept in its document (``examples``: what was played, heard
#: and predicted), so that a sweep's Fig. 14 can be drawn from a kept run without its policy
EXAMPLE_TAKES = 3
#: the version of the ``evaluate`` document; a cached eval.json of another version is remade
EVAL_VERSION = 4  # 3: simulated rebounds need 20 % of the stroke's speed (chatter is not a stroke);
#                  4: a note's stroke is the loudest of its cluster, hits 25 ms apart are one hit
#: a rebound follows its note's stroke by this much (s) ...
REBOUND_MIN, REBOUND_MAX = 0.025, 0.120
#: ... and comes at least this long before the next note (s)
REBOUND_GAP = 0.010
#: a double-stroke run: at least this share of notes with a double/triple stroke ...
DOUBLE_RUN_SHARE = 0.2
#: ... while its recall stays at least this
DOUBLE_RUN_RECALL = 0.9
#: episodes averaged at the start and at the end of the learning curve
CURVE_EPISODES = 10


def _next_times(notes: np.ndarray) -> np.ndarray:
    """For each note, the time of the next note strictly later (inf for the last ones):
    notes of both arms at one time are one beat, not each other's next note."""
    later = np.sort(notes)
    idx = np.searchsorted(later, notes, side="right")
    return np.where(idx < len(later), later[np.minimum(idx, len(later) - 1)], np.inf)


def _rebounds(stroke: float, nxt: float, candidates: np.ndarray) -> int:
    d = candidates - stroke
    return int(np.sum((d >= REBOUND_MIN) & (d <= REBOUND_MAX) & (candidates <= nxt - REBOUND_GAP)))


def multi_strokes(onsets: np.ndarray, pairs: Sequence[tuple[int, int]], notes: np.ndarray,
                  strengths: np.ndarray | None = None) -> np.ndarray:
    """Per note, how many rebounds follow its stroke: extra onsets (matched to no note,
    by ``pairs``, the (note, onset) index pairs of a one-to-one match) 25-120 ms after
    its stroke and 10 ms or more before the next note.  Unplayed notes have 0.
    Only extra onsets count: the next note's own stroke played early is that note's.

    With ``strengths``, a note's stroke is the loudest onset of its cluster
    (:func:`loudest_strokes`): a stroke played 25-120 ms early whose rebound landed on
    the beat (and was matched to the note) is that note's double stroke."""
    onsets, notes = np.asarray(onsets, float), np.asarray(notes, float)
    if strengths is not None:
        pairs = loudest_strokes(onsets, np.asarray(strengths, float), pairs, notes)
    matched = {o for _, o in pairs}
    extra = np.array([t for i, t in enumerate(onsets) if i not in matched], float)
    nxt = _next_times(notes)
    count = np.zeros(len(notes), int)
    for n, o in pairs:
        count[n] = _rebounds(onsets[o], nxt[n], extra)
    return count


def loudest_strokes(times: np.ndarray, loudness: np.ndarray, pairs: Sequence[tuple[int, int]],
                    notes: np.ndarray) -> list[tuple[int, int]]:
    """``pairs`` with each note's event replaced by a louder unmatched one 25-120 ms before
    it (the loudest such, later than the previous note + 10 ms), if there is one.

    A rebound is never louder than the stroke it comes from, so when the event matched to
    a note (the one nearest its time) follows a louder unmatched one by a rebound's
    interval, the louder one is the note's stroke, played early, and the matched one its
    rebound (docs/experiments.md, change 5)."""
    times, notes = np.asarray(times, float), np.asarray(notes, float)
    order = np.sort(notes)
    taken = {o for _, o in pairs}
    out = []
    for n, o in pairs:
        i = np.searchsorted(order, notes[n], side="left")
        prev = order[i - 1] if i > 0 else -np.inf
        d = times[o] - times
        free = [j for j in range(len(times)) if j not in taken and REBOUND_MIN <= d[j] <= REBOUND_MAX
                and times[j] >= prev + REBOUND_GAP and loudness[j] > loudness[o]]
        if free:
            j = max(free, key=lambda j: loudness[j])
            taken.discard(o)
            taken.add(j)
            o = j
        out.append((n, o))
    return out


def detected_rebounds(onsets: np.ndarray, notes: np.ndarray, window: float,
                      strengths: np.ndarray | None = None) -> np.ndarray:
    """:func:`multi_strokes` with the onsets matched one-to-one to the notes at ``window``
    (the reward's, so that a stroke played up to ``window`` early is its note's, never an
    extra onset counted as a rebound of the note before)."""
    from .reward import match_times

    return multi_strokes(onsets, match_times(notes, onsets, window).pairs, notes, strengths)


#: a simulated hit counts as a rebound only at this fraction of the matched hit's speed or more:
#: the stick's chatter on the head (bounces 4-25 ms apart, each about half as fast as the
#: one before) is not a stroke (docs/experiments.md, changes to the protocol)
REBOUND_MIN_VELOCITY = 0.2
#: an arm's hit less than this (s) after its previous hit, and no faster, is part of that hit
#: (chatter): the stick was not in the air long enough for a stroke, and the detector
#: (``onsets.min_gap``, 25 ms) cannot report two onsets closer either (docs/experiments.md, change 5)
CHATTER_GAP = 0.025


def distinct_hits(times: np.ndarray, speeds: np.ndarray) -> np.ndarray:
    """Indices (in time order) of an arm's distinct hits: a hit less than ``CHATTER_GAP``
    after the arm's previous hit and no faster than it is that hit's chatter on the head
    (a bouncing stick's hits come ever sooner and ever slower); any other hit is distinct."""
    order = np.argsort(times, kind="stable")
    t, v = np.asarray(times, float)[order], np.asarray(speeds, float)[order]
    keep = np.ones(len(t), bool)
    keep[1:] = (np.diff(t) >= CHATTER_GAP) | (v[1:] > v[:-1])
    return order[keep]


def hit_rebounds(hits: Sequence, notes: np.ndarray, arms: Sequence[str], window: float,
                 min_velocity: float = REBOUND_MIN_VELOCITY) -> np.ndarray:
    """Per note, how many times its arm hits the head again 25-120 ms after its stroke and
    before the arm's next note, from the simulator's hits (``Hit(time, arm, velocity)``),
    at ``min_velocity`` of the stroke's speed or more.  Only distinct hits count (a hit
    less than 25 ms after the arm's previous one and no faster is chatter, :func:`distinct_hits`).  Each
    arm's notes are matched one-to-one to that arm's distinct hits within ``window`` (the
    least total distance, as the onsets are), and a note's stroke is the fastest hit of
    its cluster (:func:`loudest_strokes`); a hit matched to a note is never another
    note's rebound."""
    from .reward import match_times

    notes = np.asarray(notes, float)
    count = np.zeros(len(notes), int)
    for arm in sorted(set(arms)):
        idx = np.array([i for i, a in enumerate(arms) if a == arm], int)
        mine = [(h.time, abs(h.velocity)) for h in hits if h.arm == arm]
        if not mine:
            continue
        keep = distinct_hits(np.array([t for t, _ in mine]), np.array([v for _, v in mine]))
        times = np.array([mine[i][0] for i in keep], float)
        speed = np.array([mine[i][1] for i in keep], float)
        pairs = match_times(notes[idx], times, window).pairs
        pairs = loudest_strokes(times, speed, pairs, notes[idx])
        matched = {h for _, h in pairs}
        nxt = _next_times(notes[idx])
        for n, h in pairs:
            free = np.array([t for i, t in enumerate(times)
                             if i not in matched and speed[i] >= min_velocity * speed[h]], float)
            count[idx[n]] = _rebounds(times[h], nxt[n], free)
    return count


def episodic(run: Run, key: str = "r") -> np.ndarray:
    """Per complete episode, the sum of ``key`` over its steps (metrics read in order)."""
    m = run.metrics()
    T = int(run.info["steps"])
    n = len(m) // T
    return np.array([x[key] or 0.0 for x in m[: n * T]], float).reshape(n, T).sum(axis=1)


def take_outcome(onsets: np.ndarray, notes: np.ndarray, window: float, hits: Sequence | None = None,
                 arms: Sequence[str] = (), strengths: np.ndarray | None = None) -> dict:
    """One take's numbers: precision, recall, F1, extra strokes, and the shares of notes with
    a double/triple stroke (``multi``) and with a triple stroke (``triple``), from the
    detected onsets (with their ``strengths``: a note's stroke is the loudest of its
    cluster) and (``*_hits``; None without ``hits``) from the simulator's hits."""
    from .reward import match_times

    onsets, notes = np.asarray(onsets, float), np.asarray(notes, float)
    match = match_times(notes, onsets, window)
    k = len(match.pairs)
    p, q = k / max(len(onsets), 1), k / max(len(notes), 1)
    rebounds = multi_strokes(onsets, match.pairs, notes, strengths)
    out = {"precision": p, "recall": q, "f1": 0.0 if p + q == 0 else 2 * p * q / (p + q),
           "extra": float(len(onsets) - k), "multi": float(np.mean(rebounds >= 1)) if len(notes) else 0.0,
           "triple": float(np.mean(rebounds >= 2)) if len(notes) else 0.0, "multi_hits": None, "triple_hits": None}
    if hits is not None:
        truth = hit_rebounds(hits, notes, arms, window)
        out["multi_hits"] = float(np.mean(truth >= 1)) if len(notes) else 0.0
        out["triple_hits"] = float(np.mean(truth >= 2)) if len(notes) else 0.0
    return out


#: the per-take numbers that ``evaluate`` averages over a run's takes
TAKE_METRICS = ("precision", "recall", "f1", "extra", "multi", "triple", "multi_hits", "triple_hits")


def double_stroke_run(multi: float, recall: float) -> bool:
    """A run that ends with double/triple strokes on >= 20 % of the notes, recall >= 0.9."""
    return bool(multi >= DOUBLE_RUN_SHARE and recall >= DOUBLE_RUN_RECALL)


def evaluate(run: str | Path | Run, takes: int) -> dict:
    """The learning curve's ends and ``takes`` plays of the final policy, as plain numbers."""
    from .play import play

    run = run if isinstance(run, Run) else Run.open(run)
    if not (run.path / "policy.pt").exists():
        raise RunError(f"{str(run.path)!r} has no final policy yet (the run is not finished)")
    cfg = run.cfg
    pattern, played = play(run, cfg, repeat=takes)
    r, r_ext = episodic(run, "r"), episodic(run, "r_ext")
    k = CURVE_EPISODES
    notes, arms = np.array(pattern.times), [n.arm for n in pattern.notes]
    sim = cfg.rig == "sim"  # only the simulated rig knows its hits
    per_take = [take_outcome(t.onsets.times, notes, cfg.reward.window, t.hits if sim else None, arms,
                             t.onsets.strengths) for t in played]
    means = {m: None if per_take[0][m] is None else float(np.mean([x[m] for x in per_take]))
             for m in TAKE_METRICS}
    return {"version": EVAL_VERSION, "path": str(run.path), "midi": run.info["midi"],
            "intrinsic": run.info["intrinsic"], "seed": run.info.get("seed"), "takes": takes,
            "window": cfg.reward.window,
            "r_first": float(r[:k].mean()), "r_last": float(r[-k:].mean()),
            "r_ext_first": float(r_ext[:k].mean()), "r_ext_last": float(r_ext[-k:].mean()),
            **means, "double_run": double_stroke_run(means["multi"], means["recall"]),
            "params": played[0].to_dict(pattern, cfg)["params"],
            "examples": [t.to_dict(pattern, cfg) for t in played[:EXAMPLE_TAKES]]}
