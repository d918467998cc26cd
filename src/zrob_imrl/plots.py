"""Figures in the paper's style, written to PNG with matplotlib's Agg backend.

Colours follow the paper: MIDI notes green, detected onsets red, the internal model's
predicted onsets purple.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

MIDI_GREEN = "#2ca02c"
ONSET_RED = "#d62728"
PREDICTED_PURPLE = "#9467bd"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` atomically in the format its extension names (PNG without one)."""
    from .errors import FileError
    from .fsio import atomic_file

    path = Path(path)
    fmt = path.suffix[1:].lower() or "png"
    try:
        if fmt not in fig.canvas.get_supported_filetypes():
            raise FileError(f"cannot write {str(path)!r}: plots are written as "
                            f"{', '.join(sorted(fig.canvas.get_supported_filetypes()))} (by extension)")
        with atomic_file(path) as f:
            fig.savefig(f, format=fmt, dpi=120, bbox_inches="tight")
    finally:
        _pyplot().close(fig)
    return path


def plot_onsets(path: str | Path, audio: np.ndarray, sr: int, onset_times: Sequence[float],
                envelope: np.ndarray | None = None, envelope_hop: int | None = None,
                note_times: Sequence[float] | None = None, offset: float = 0.0,
                title: str = "", onset_strengths: Sequence[float] | None = None,
                strength_unit: str = "amplitude, full scale 1") -> Path:
    """Paper Fig. 9: waveform with MIDI notes (green) and detected onsets (red), and the envelope.

    Times are shown in pattern time: audio sample 0 is at ``offset`` seconds.  With
    ``onset_strengths`` (``Onsets.strengths``, the numbers ``zrob onsets`` prints) a panel
    shows each onset's strength in ``strength_unit``; the envelope panel shows the detection
    function the onsets were picked from (mean rise of the mel bands, dB), another quantity.
    """
    plt = _pyplot()
    panels = ["wave"] + (["strength"] if onset_strengths is not None else []) \
        + (["envelope"] if envelope is not None else [])
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 2.6 * len(panels)), sharex=True, squeeze=False)
    ax = axes[0, 0]
    t = offset + np.arange(len(audio)) / sr
    ax.plot(t, audio, color="0.35", lw=0.6)
    for i, x in enumerate(note_times or []):
        ax.axvline(x, color=MIDI_GREEN, lw=2.0, alpha=0.8, label="MIDI" if i == 0 else None)
    for i, x in enumerate(onset_times):
        ax.axvline(x, color=ONSET_RED, lw=1.0, ls="--", label="detected" if i == 0 else None)
    ax.set_ylabel("amplitude")
    ax.set_title(title or "onsets")
    if note_times or len(onset_times):
        ax.legend(loc="upper right", fontsize=8)
    if onset_strengths is not None:
        ax_s = axes[panels.index("strength"), 0]
        ax_s.vlines(onset_times, 0.0, onset_strengths, color=ONSET_RED, lw=1.6)
        ax_s.plot(onset_times, onset_strengths, "o", color=ONSET_RED, ms=4)
        ax_s.set_ylim(bottom=0.0)
        ax_s.set_ylabel(f"onset strength\n({strength_unit})")
    if envelope is not None:
        ax2 = axes[panels.index("envelope"), 0]
        te = offset + np.arange(len(envelope)) * (envelope_hop or 1) / sr
        ax2.plot(te, envelope, color="tab:blue", lw=0.8)
        for x in onset_times:
            ax2.axvline(x, color=ONSET_RED, lw=1.0, ls="--")
        ax2.set_ylabel("detection envelope\n(mean band rise, dB)")
    axes[-1, 0].set_xlabel("pattern time (s)")
    return _save(fig, path)


def plot_sim(path: str | Path, traces: dict, hits: Sequence, note_times: Sequence[float] = (),
             title: str = "") -> Path:
    """Stick (first joint) angle, gripper angle and hits over time for each simulated arm."""
    plt = _pyplot()
    names = list(traces)
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    colours = dict(zip(names, ["tab:blue", "tab:orange", "tab:purple", "tab:brown"]))
    for name in names:
        tr = traces[name]
        axes[0].plot(tr.t, tr.theta, color=colours[name], lw=1.0, label=f"{name} theta")
        axes[1].plot(tr.t, tr.phi, color=colours[name], lw=1.0, label=f"{name} phi")
    for ax in axes:
        for i, x in enumerate(note_times):
            ax.axvline(x, color=MIDI_GREEN, lw=1.5, alpha=0.6, label="MIDI" if i == 0 else None)
    for name in names:
        ht = [h.time for h in hits if h.arm == name]
        if ht:
            y = np.interp(ht, traces[name].t, traces[name].theta)
            axes[0].scatter(ht, y, marker="v", color=ONSET_RED, zorder=5, s=28,
                            label="hits" if name == names[0] else None)
    axes[0].set_ylabel("stick angle theta (rad)")
    axes[1].set_ylabel("gripper angle phi (rad)")
    axes[1].set_xlabel("pattern time (s)")
    axes[0].set_title(title or "simulated arms")
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[1].legend(loc="upper right", fontsize=8, ncol=2)
    return _save(fig, path)


def plot_performance(path: str | Path, takes: Sequence, note_times: Sequence[float], duration: float,
                     title: str = "") -> Path:
    """Paper Fig. 14: per take, MIDI onsets (green), detected (red), predicted (purple)."""
    plt = _pyplot()
    n = len(takes)
    fig, axes = plt.subplots(n, 1, figsize=(10, 1.5 + 1.1 * n), sharex=True, squeeze=False)
    for i, take in enumerate(takes):
        ax = axes[i, 0]
        if take.audio is not None:
            t = take.t0 + np.arange(len(take.audio)) / take.sr
            peak = max(float(np.abs(take.audio).max()), 1e-9)
            ax.plot(t, 0.5 + 0.45 * take.audio / peak, color="0.8", lw=0.4, zorder=0)
        ax.vlines(note_times, 0.68, 1.0, color=MIDI_GREEN, lw=2.2, label="MIDI")
        ax.vlines(take.onsets.times, 0.34, 0.66, color=ONSET_RED, lw=1.6, label="detected")
        ax.vlines(take.predicted.times, 0.0, 0.32, color=PREDICTED_PURPLE, lw=1.6, label="predicted")
        ax.set_yticks([])
        ax.set_ylim(0, 1)
        ax.set_xlim(-0.1, duration + 0.15)
        ax.set_ylabel(f"take {i + 1}", rotation=0, ha="right", va="center")
        if i == 0:
            ax.legend(loc="upper right", fontsize=8, ncol=3, bbox_to_anchor=(1.0, 1.35))
    axes[0, 0].set_title(title or "performance", loc="left")
    axes[-1, 0].set_xlabel("pattern time (s)")
    return _save(fig, path)


def _band(ax, x, rows: np.ndarray, colour, label: str, ls: str = "-") -> None:
    """The mean of ``rows`` over runs, and a +- one SD band when there is more than one run."""
    mean = rows.mean(axis=0)
    ax.plot(x, mean, color=colour, lw=1.4, ls=ls, label=label, marker="o" if len(x) < 20 else None, ms=3)
    if len(rows) > 1:
        sd = rows.std(axis=0)
        ax.fill_between(x, mean - sd, mean + sd, color=colour, alpha=0.15 if ls != "-" else 0.2, lw=0)


def _runs_text(n: int) -> str:
    """What a curve over ``n`` runs shows: "one run", or "mean and SD over n runs"."""
    return "one run" if n == 1 else f"mean and SD over {n} runs"


def _summary(ns: list[int]) -> str:
    """The runs behind a figure's curves, for its title (groups may differ in size)."""
    if len(set(ns)) > 1:
        return "mean and SD over the runs of each group"
    if ns[0] == 1 and len(ns) > 1:
        return "one run per group"
    return _runs_text(ns[0])


def training_figures(groups: dict[str, dict[str, np.ndarray]]) -> dict[str, object]:
    """The matplotlib figures of :func:`plot_training`, by file stem, not yet saved.

    ``episodic_reward`` (Figs. 12 and 13A): per group the episodic total reward r and,
    dashed, its extrinsic part r_ext (one curve ``r = r_ext`` for a group without the
    intrinsic reward, where they are equal).  ``intrinsic_reward`` (Figs. 13B-F), only
    when a group has the intrinsic reward: per such group r and r_int.  A group of
    several runs is drawn as mean +- one SD and says so; a single run is just its curve.
    """
    plt = _pyplot()
    from matplotlib.ticker import MaxNLocator

    items = sorted(groups.items())
    ns = [len(g["r"]) for _, g in items]
    mixed = len(set(ns)) > 1
    figs: dict[str, object] = {}
    cmap = plt.get_cmap("tab10")
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for i, (label, g) in enumerate(items):
        x = np.arange(1, g["r"].shape[1] + 1)
        n = len(g["r"])
        tail = f" ({_runs_text(n)})" if mixed else ""
        if g.get("intrinsic"):
            _band(ax, x, g["r"], cmap(i % 10), f"{label}: r{tail}")
            _band(ax, x, g["r_ext"], cmap(i % 10), f"{label}: r_ext{tail}", ls="--")
        else:
            _band(ax, x, g["r"], cmap(i % 10), f"{label}: r = r_ext{tail}")
    ax.set_xlabel("episode")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("episodic reward (sum over steps)")
    ax.set_title(f"episodic reward r and extrinsic r_ext, {_summary(ns)}")
    ax.legend(fontsize=8)
    figs["episodic_reward"] = fig
    intrinsic = [(label, g) for label, g in items if g.get("intrinsic")]
    if intrinsic:
        n_ax = len(intrinsic)
        fig, axes = plt.subplots(n_ax, 1, figsize=(9, 2.4 * n_ax), sharex=True, squeeze=False)
        for i, (label, g) in enumerate(intrinsic):
            ax = axes[i, 0]
            x = np.arange(1, g["r"].shape[1] + 1)
            _band(ax, x, g["r"], "tab:blue", "total r")
            ax2 = ax.twinx()
            _band(ax2, x, g["r_int"], PREDICTED_PURPLE, "intrinsic r_int")
            ax.set_ylabel("total")
            ax2.set_ylabel("intrinsic", color=PREDICTED_PURPLE)
            ax.set_title(f"{label}, {_runs_text(len(g['r']))}", loc="left", fontsize=9)
            lines = ax.get_legend_handles_labels()
            lines2 = ax2.get_legend_handles_labels()
            ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=7, loc="lower right")
        axes[-1, 0].set_xlabel("episode")
        axes[-1, 0].xaxis.set_major_locator(MaxNLocator(integer=True))
        figs["intrinsic_reward"] = fig
    return figs


def plot_training(out_dir: str | Path, groups: dict[str, dict[str, np.ndarray]], name: str = "") -> list[Path]:
    """Paper Figs. 12 and 13 from per-run episodic sums (see :func:`training_figures`).

    ``groups``: label -> {"intrinsic": bool, "r": (runs, episodes), "r_ext": ..., "r_int": ...}
    (``train.episodic_groups``).  Writes ``<name>-episodic_reward.png`` and, for groups
    with an intrinsic reward, ``<name>-intrinsic_reward.png`` into ``out_dir`` (without
    ``name``: ``episodic_reward.png``, ``intrinsic_reward.png``).
    """
    out_dir = Path(out_dir)
    return [_save(fig, out_dir / (f"{name}-{stem}.png" if name else f"{stem}.png"))
            for stem, fig in training_figures(groups).items()]


def training_plot_dir(run_dirs: Sequence[str | Path]) -> Path:
    """Where ``zrob plot`` writes by default: the run's directory for one run; for several,
    their common parent (``runs/`` usually), or the first run's directory when they share
    nothing but the filesystem root."""
    dirs = [Path(p).resolve() for p in run_dirs]
    if len(dirs) == 1:
        return dirs[0]
    common = Path(os.path.commonpath([str(d.parent) for d in dirs]))
    return dirs[0] if common == Path(common.anchor) else common


def training_plot_name(run_dirs: Sequence[str | Path], groups: Iterable[str]) -> str:
    """The file name prefix of ``zrob plot``'s figures, so that one plot does not overwrite another.

    One run: its directory name.  Several: the group labels joined by ``+``, the number of
    runs and a digest of the run directories (the same runs give the same name, in any order).
    """
    dirs = sorted(str(Path(p).resolve()) for p in run_dirs)
    if len(dirs) == 1:
        return Path(dirs[0]).name
    labels = "+".join(re.sub(r"[^A-Za-z0-9._-]+", "-", g).strip("-") for g in sorted(groups))
    digest = hashlib.sha1("\n".join(dirs).encode()).hexdigest()[:6]
    return f"{labels[:80]}-{len(dirs)}runs-{digest}"
