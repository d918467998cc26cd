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
                title: str = "") -> Path:
    """Paper Fig. 9: waveform with MIDI notes (green) and detected onsets (red), and the envelope.

    Times are shown in pattern time: audio sample 0 is at ``offset`` seconds.
    """
    plt = _pyplot()
    rows = 2 if envelope is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(10, 2.6 * rows), sharex=True, squeeze=False)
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
    if envelope is not None:
        ax2 = axes[1, 0]
        te = offset + np.arange(len(envelope)) * (envelope_hop or 1) / sr
        ax2.plot(te, envelope, color="tab:blue", lw=0.8)
        for x in onset_times:
            ax2.axvline(x, color=ONSET_RED, lw=1.0, ls="--")
        ax2.set_ylabel("onset strength (dB rise)")
    axes[-1, 0].set_xlabel("time (s)")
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
