"""Score a run's recorded takes again with the current onset detector and config.

    zrob rescore RUN [--set onsets.min_prob=0.4] [--config FILE]

Every take recorded in ``RUN/takes`` (``zrob_imrl.data``) is read back from its FLAC
file and scored as training scored it: onsets detected and placed in pattern time
(the stored ``t0``, with the latency the take was aligned with replaced by the current
``audio.latency``), matched to the notes, ``r_ext``.  ``r_int`` is recomputed by
replaying Algorithm 2 over the run's actions with the new observations: a fresh
internal model from the run's seed, its memory reset every episode, exactly as the
trainer built it.  What the agent did is what it did; only how it is heard changes.

The result is a new table beside the old one, ``RUN/rescored/<name>.parquet`` (the old
``takes/`` is never touched), and a summary: onsets added and removed per take (an
onset within ``match`` seconds of an old one is the same onset), the reward shift per
episode.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Iterable

import numpy as np

from .data import DataError, _write_table, read_takes

#: two onsets closer than this (s) are the same onset when old and new are compared
SAME_ONSET = 0.005


@dataclass
class Rescore:
    """What :func:`rescore` found, and where it wrote the new table."""

    path: Path                     # the new table
    takes: int
    added: int                     # onsets the new detector finds that the old did not
    removed: int                   # onsets the old detector found that the new does not
    changed_takes: int             # takes whose onsets differ at all
    episodes: list[dict] = field(default_factory=list)   # per episode: r_ext and r_int before/after

    def to_dict(self) -> dict:
        return {"path": str(self.path), "takes": self.takes, "added": self.added, "removed": self.removed,
                "changed_takes": self.changed_takes, "episodes": self.episodes}


def _diff(old: np.ndarray, new: np.ndarray, tol: float = SAME_ONSET) -> tuple[int, int]:
    """(added, removed) between two sorted onset-time arrays, one-to-one within ``tol``."""
    from .reward import match_times

    m = match_times(np.asarray(old, float), np.asarray(new, float), tol)
    return len(m.extra), m.missed


def rescore(run_path: str | Path, config: str | Path | None = None, overrides: Iterable[str] = (),
            name: str | None = None) -> Rescore:
    """Rescore every recorded take of ``run_path``; write ``RUN/rescored/<name>.parquet``."""
    import pyarrow as pa
    import soundfile as sf
    import torch

    from .agent import Curiosity
    from .audio.features import n_bins, onset_vector
    from .audio.onsets import detect_onsets
    from .config import load_config
    from .errors import AudioError
    from .memory import hold_freed_memory
    from .reward import extrinsic_reward, match_onsets
    from .score import load_midi
    from .train import Run

    run = Run.open(run_path)
    cfg = load_config(config, overrides, base=run.cfg)
    pattern = load_midi(run.midi, cfg)
    table = read_takes(run.path)
    if table.num_rows == 0:
        raise DataError(f"{str(run.path)!r} has no recorded takes (was it trained with train.record: false?)")
    rows = table.to_pylist()
    intrinsic = bool(run.info["intrinsic"])
    torch.set_num_threads(cfg.train.threads)
    hold_freed_memory()  # each take's detection reuses the last one's pages (memory.py)

    a_cfg = cfg.agent
    cur = None
    s = None
    out_rows, episode_sums = [], {}
    added = removed = changed = 0
    for row in rows:
        if row["step"] == 1 or cur is None:
            if cur is None:
                cur = Curiosity(n_bins(cfg), len(row["action"]), cfg.curiosity, seed=cfg.seed + 1,
                                state_hidden=a_cfg.critic_state_hidden, action_hidden=a_cfg.critic_action_hidden,
                                merged_hidden=a_cfg.critic_merged_hidden)
            cur.reset()
            s = np.zeros(cur.obs_dim, np.float32)
        if not row.get("audio"):
            raise DataError(f"take {row['episode']}/{row['step']} of {str(run.path)!r} has no audio to rescore")
        path = run.path / row["audio"]
        try:
            audio, sr = sf.read(path, dtype="float32", always_2d=False)
        except (RuntimeError, OSError) as exc:
            raise AudioError(f"cannot read {str(path)!r}: {exc}") from None
        t0 = float(row["t0"]) + float(row["latency"]) - cfg.audio.latency
        onsets = detect_onsets(audio, int(sr), cfg).shifted(t0)
        match = match_onsets(onsets, pattern, cfg.reward.window)
        r_ext = float(extrinsic_reward(onsets, pattern, cfg, match))
        s2 = onset_vector(onsets, cfg)
        a = np.asarray(row["action"], np.float32)
        r_int = float(cur.reward(s, a, s2))
        s = s2
        r = cur.combine(r_ext, r_int) if intrinsic else r_ext
        plus, minus = _diff(np.asarray(row["onset_times"] or [], float), onsets.times)
        added, removed, changed = added + plus, removed + minus, changed + int(plus > 0 or minus > 0)
        out_rows.append({"episode": row["episode"], "step": row["step"], "take": row["take"],
                         "onset_times": [float(x) for x in onsets.times],
                         "onset_strengths": [float(x) for x in onsets.strengths],
                         "r_ext": r_ext, "r_int": r_int, "r": r, "extra": len(match.extra), "missed": match.missed,
                         "timing_error_ms": None if np.isnan(match.timing_error_ms) else float(match.timing_error_ms),
                         "latency": cfg.audio.latency, "onsets_added": plus, "onsets_removed": minus,
                         "r_ext_before": row["r_ext"], "r_int_before": row["r_int"]})
        e = episode_sums.setdefault(row["episode"], {"episode": row["episode"], "takes": 0, "r_ext_before": 0.0,
                                                     "r_ext_after": 0.0, "r_int_before": 0.0, "r_int_after": 0.0})
        e["takes"] += 1
        e["r_ext_before"] += row["r_ext"]
        e["r_ext_after"] += r_ext
        e["r_int_before"] += row["r_int"]
        e["r_int_after"] += r_int
    name = name or datetime.now().strftime("%Y%m%d-%H%M%S")
    out = run.path / "rescored" / f"{name}.parquet"
    _write_table(pa.Table.from_pylist(out_rows), out)
    return Rescore(out, len(out_rows), added, removed, changed, list(episode_sums.values()))
