"""Figures in the paper's style, written to PNG with matplotlib's Agg backend.

Colours follow the paper: MIDI notes green, detected onsets red, the internal model's
predicted onsets purple.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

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
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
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


def _band(ax, x, rows: np.ndarray, colour, label: str) -> None:
    mean = rows.mean(axis=0)
    ax.plot(x, mean, color=colour, lw=1.4, label=f"{label} (n={len(rows)})",
            marker="o" if len(x) < 20 else None, ms=3)
    if len(rows) > 1:
        sd = rows.std(axis=0)
        ax.fill_between(x, mean - sd, mean + sd, color=colour, alpha=0.2, lw=0)


def plot_training(out_dir: str | Path, groups: dict[str, dict[str, np.ndarray]]) -> list[Path]:
    """Paper Figs. 12 and 13 from per-run episodic sums.

    ``groups``: label -> {"r": (runs, episodes), "r_ext": ..., "r_int": ...}; the band is
    the mean +- one SD over the runs of a group.  Writes ``episodic_reward.png``
    (Fig. 12 and Fig. 13A) and, for groups with an intrinsic reward, ``intrinsic_reward.png``
    (Fig. 13B-F: the total and the intrinsic reward per group).
    """
    plt = _pyplot()
    out_dir = Path(out_dir)
    paths = []
    cmap = plt.get_cmap("tab10")
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for i, (label, g) in enumerate(sorted(groups.items())):
        _band(ax, np.arange(1, g["r"].shape[1] + 1), g["r"], cmap(i % 10), label)
    ax.set_xlabel("episode")
    ax.set_ylabel("episodic reward (sum over steps)")
    ax.set_title("episodic reward, mean and SD over runs")
    ax.legend(fontsize=8)
    paths.append(_save(fig, out_dir / "episodic_reward.png"))
    intrinsic = {k: g for k, g in sorted(groups.items()) if g.get("intrinsic")}
    if intrinsic:
        n = len(intrinsic)
        fig, axes = plt.subplots(n, 1, figsize=(9, 2.4 * n), sharex=True, squeeze=False)
        for i, (label, g) in enumerate(intrinsic.items()):
            ax = axes[i, 0]
            x = np.arange(1, g["r"].shape[1] + 1)
            _band(ax, x, g["r"], "tab:blue", "total r")
            ax2 = ax.twinx()
            _band(ax2, x, g["r_int"], PREDICTED_PURPLE, "intrinsic r_int")
            ax.set_ylabel("total")
            ax2.set_ylabel("intrinsic", color=PREDICTED_PURPLE)
            ax.set_title(label, loc="left", fontsize=9)
            lines = ax.get_legend_handles_labels()
            lines2 = ax2.get_legend_handles_labels()
            ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=7, loc="lower right")
        axes[-1, 0].set_xlabel("episode")
        paths.append(_save(fig, out_dir / "intrinsic_reward.png"))
    return paths
