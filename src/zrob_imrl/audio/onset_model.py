"""The learned stage of onset detection: which envelope peaks are strokes, and when each began.

The onset envelope (``onsets.onset_envelope``) rises for every stroke, but on a snare's
sustained tail it rises as much for the wires' own rattle as for a quiet rebound stroke.
A small convolutional network looks at the 105 ms of band energies around each
candidate peak (16 bands, every 2.9 ms, in dB relative to the level just before the
peak) and answers two things: how likely the peak belongs to a stroke, and how far the
stroke's onset lies from the peak.  Every candidate of a stroke votes for that
stroke's time; votes closer than ``GROUP`` are one onset.  So the several peaks that a
slowly building hit raises fall together into one onset, and a rebound 35 ms later
keeps its own.

The weights (``onset_model.npz``, 29 506 numbers: training recipe 10, feature version 4,
threshold 0.3, since 2026-12-24) were trained by ``scripts/train_onset_model.py`` on scenes
made from recorded snare hits that the benchmark does not use; ``docs/onsets.md`` gives the
training set and the figures.  The models shipped before it stay in the package as
``onset_model_1.npz`` and ``onset_model_2.npz`` (``SHIPPED``).
Inference is numpy (the convolutions' operands laid out by the compiled copies of
``kernels.py``): no torch at import or run time.
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import numpy as np
from threadpoolctl import ThreadpoolController

from ..errors import AudioError

# the feature layout; the weights file records the same numbers and is refused if they differ
BANDS = 16     # groups of mel bands
BEFORE = 24    # frames before the candidate peak in the patch (70 ms at a 2.9 ms hop)
AFTER = 12     # frames after it (35 ms)
# a model may look further back (``before`` in its file, 48: 140 ms; docs/onsets.md, rule 19);
# its patch then begins earlier and ends at the same frame, so a shorter one is its last frames
MAX_BEFORE = 96
# per feature version: (patch channels, scalars) a model of that version reads; every version's
# features begin with version 1's.  1: band levels, envelope; scalar context (the shipped model).
# 2: and each band's level above the decay of the tail before the candidate (``tail_residual``),
# and that decay's slope (docs/onsets.md, "Rebounds under a ringing tail").  3: version 1's and
# each band's level above the take's own tail (``template_residual``: what the drum's other
# strokes rang like at the same time after their peak), the time since that stroke, how many
# strokes the tail was read from and the candidate's strength against the stroke's.
# 4: version 1's and each band group's phase deviation (``onsets.phase_deviation``: how much of
# the spectrum the frame before, its phase advanced, did not predict; docs/onsets.md, "The phase
# of the tail"; the shipped model's since 2026-12-24).
LAYOUTS = {1: (BANDS + 1, BANDS + 6), 2: (2 * BANDS + 1, 2 * BANDS + 6), 3: (2 * BANDS + 1, BANDS + 9),
           4: (2 * BANDS + 1, BANDS + 6)}
# version 4's deviation is clipped to this range (dB): under it a mode is predicted, over it noise
DEVIATION_DB = (-40.0, 20.0)
FEATURE_VERSION = 4  # the shipped model's
N_SCALARS = LAYOUTS[FEATURE_VERSION][1]
# the tail's decay is fitted from its band's highest level in the patch up to the reference
# frame, over at least this many frames (9 ms); over fewer the tail is taken as flat
MIN_FIT = 3
# version 3's take tail: the frames after a stroke's peak that it covers (140 ms), which
# candidates are strokes it is read from (within this many dB of the take's strongest, the
# strongest within ANCHOR_GAP frames), and how far after such a stroke a candidate may be
# (frames) to be read against it
TAIL = 48
ANCHOR_DB = -10.0
ANCHOR_GAP = 6
MIN_AFTER = 2
# votes for onset times closer than this are one onset
GROUP = 0.008
# the decision threshold of a model file that records none (every model before recipe 10 with
# feature version 4 was trained and scored at it); ``onsets.min_prob`` empty uses the model's own
DEFAULT_MIN_PROB = 0.5
MODEL_FILE = "onset_model.npz"
#: the models shipped with the package, by the name ``onsets.model`` gives them (``""`` is the
#: newest, ``MODEL_FILE``).  An older one stays so that a run made with it resumes and is
#: evaluated with the detector that gave its rewards (``train.Run.cfg``): 1 is training recipe 1
#: (shipped until 2026-12-23), 2 recipe 7, which has also heard servo clicks alone (until
#: 2026-12-24), both feature version 1 at 0.5; 3 recipe 10 (drums no kit has, too) with feature
#: version 4 (the phase deviation) at its threshold 0.3 (docs/onsets.md, "The shipped model
#: since 2026-12-24").
SHIPPED: dict[str, str] = {"shipped:1": "onset_model_1.npz", "shipped:2": "onset_model_2.npz", "shipped:3": MODEL_FILE}


class Features(NamedTuple):
    """Per candidate: the band-energy patch (n, BANDS + 1, T) and scalar context (n, N_SCALARS)."""

    patch: np.ndarray
    scalars: np.ndarray


def features(env: np.ndarray, power: np.ndarray, background: np.ndarray, n_fft: int,
             idx: np.ndarray, strengths: np.ndarray, snr: np.ndarray, lag: int, version: int = 1,
             plain: bool = False, strongest: float | None = None,
             deviation: np.ndarray | None = None, before: int = BEFORE) -> Features:
    """The network's input (feature ``version``, ``LAYOUTS``) for the candidate frames ``idx``.

    ``patch``: each band group's level (percussive power over the stationary background,
    dB) relative to its level ``lag`` frames before the candidate, from ``before`` frames
    before (``BEFORE``, or a model's own look-back) to ``AFTER`` after, plus the onset envelope
    on the same frames.
    ``scalars``: the background level of each group against that reference, the
    candidate's envelope height, the envelope's median and spread over the take, its
    strength relative to the take's strongest candidate (dB; ``strongest``, or the largest of
    ``strengths``), its SNR and its height in
    robust deviations.  Version 2 adds, per group, ``tail_residual``'s level above the
    tail's fitted decay on the same frames, and the decay's slope (dB per frame).  Version 3
    adds instead, per group, ``template_residual``'s level above the take's other strokes'
    tails, and its three scalars.  Version 4 adds, per group, the mean of ``deviation``
    (``onsets.phase_deviation``, (mel bands, frames)) over the group's mel bands on the same
    frames, clipped to ``DEVIATION_DB``.

    ``plain=True`` computes it with numpy alone (the reference form); the default does the
    sums, gathers and the scalars' arithmetic in compiled loops (:func:`_features_compiled`),
    which give the same bits.  No candidates: empty arrays of the version's layout.
    """
    if len(idx) == 0:
        channels, scalars = LAYOUTS[version]
        return Features(np.zeros((0, channels, before + AFTER + 1), np.float32), np.zeros((0, scalars), np.float32))
    strongest = float(strengths.max()) if strongest is None else strongest
    if version == 4:
        if deviation is None:
            raise AudioError("feature version 4 needs the signal's phase deviation (onsets.phase_deviation)")
        base = features(env, power, background, n_fft, idx, strengths, snr, lag, 1, plain, strongest, before=before)
        if plain:
            return Features(np.concatenate([base.patch, deviation_patch(deviation, idx, before)], axis=1), base.scalars)
        from .kernels import deviation_groups

        patch = np.empty((len(idx), LAYOUTS[4][0], before + AFTER + 1), dtype=np.float32)
        patch[:, :BANDS + 1] = base.patch
        edges = np.linspace(0, deviation.shape[0], BANDS + 1).astype(np.int64)
        deviation_groups(deviation, np.asarray(idx, dtype=np.int64), edges, before, AFTER,
                         np.float32(DEVIATION_DB[0]), np.float32(DEVIATION_DB[1]), patch, BANDS + 1)
        return Features(patch, base.scalars)
    if not plain:
        return _features_compiled(env, power, background, n_fft, idx, strengths, snr, lag, version, strongest, before)
    edges = np.linspace(0, power.shape[0], BANDS + 1).astype(int)[:-1]
    Pg = np.add.reduceat(power, edges, axis=0)
    Bg = np.add.reduceat(np.broadcast_to(background, power.shape), edges, axis=0)
    eps = 1e-10 * n_fft
    level = 10.0 * np.log10(Pg + Bg + eps)
    floor = 10.0 * np.log10(Bg + eps)
    pad = before + lag + 1
    level_p = np.pad(level, ((0, 0), (pad, AFTER + 1)), mode="edge")
    floor_p = np.pad(floor, ((0, 0), (pad, AFTER + 1)), mode="edge")
    env_p = np.pad(env, (pad, AFTER + 1))
    c = np.asarray(idx, dtype=int) + pad
    win = np.arange(-before, AFTER + 1)
    ref = level_p[:, c - lag]                                      # (BANDS, n)
    X = level_p[:, c[:, None] + win[None, :]] - ref[:, :, None]    # (BANDS, n, T)
    X = np.concatenate([np.transpose(X, (1, 0, 2)), env_p[c[:, None] + win[None, :]][:, None, :]], axis=1)
    med = float(np.median(env))
    mad = 1.4826 * float(np.median(np.abs(env - med)))
    height = env[idx]
    rel = 20.0 * np.log10(strengths / max(strongest, 1e-30) + 1e-9)
    S = np.column_stack([(floor_p[:, c] - ref).T, height, np.full(len(idx), med), np.full(len(idx), mad),
                         rel, snr, (height - med) / (mad + 0.05)])
    if version == 2:
        R, slope = tail_residual(level_p[:, c[:, None] + win[None, :]], before - lag)
        X = np.concatenate([X, np.transpose(R, (1, 0, 2))], axis=1)
        S = np.column_stack([S, slope.T])
    if version == 3:
        R, S3 = template_residual(level, np.asarray(idx, dtype=np.int64), rel, before)
        X = np.concatenate([X, R], axis=1)
        S = np.column_stack([S, S3])
    return Features(X.astype(np.float32), S.astype(np.float32))


def patch_frames(idx: np.ndarray, n: int, before: int = BEFORE) -> np.ndarray:
    """Which of ``n`` frames the patches around ``idx`` read (bool per frame): ``before`` before
    to ``AFTER`` after each, and the first or last frame where a patch reaches past the signal
    (its edge frame stands in for the frames beyond)."""
    need = np.zeros(n, dtype=bool)
    for c in np.asarray(idx, dtype=int):
        a, b = c - before, c + AFTER + 1
        need[max(a, 0):min(b, n)] = True
        if a < 0:
            need[0] = True
        if b > n:
            need[n - 1] = True
    return need


def deviation_patch(deviation: np.ndarray, idx: np.ndarray, before: int = BEFORE) -> np.ndarray:
    """Version 4's channels (n, BANDS, T): ``deviation`` on the patch's frames around ``idx`` (the
    edge frames standing in beyond the signal, as for the levels), averaged over each band
    group's mel bands (the groups of the level channels) and clipped.  Only the patches' frames
    need to hold values (``patch_frames``); the others are averaged too but never gathered.
    The reference form (``features(plain=True)``) of ``kernels.deviation_groups``, which
    averages the patches' frames alone, with the same bits."""
    frames = np.clip(np.asarray(idx, dtype=int)[:, None] + np.arange(-before, AFTER + 1), 0, deviation.shape[1] - 1)
    edges = np.linspace(0, deviation.shape[0], BANDS + 1).astype(int)
    # each group's mean on every frame, then the patches' frames of it: the same means (each
    # frame's own bands added in the same order) for a sixteenth of the gather
    g = np.stack([deviation[a:b].mean(axis=0) for a, b in zip(edges[:-1], edges[1:])])  # (BANDS, frames)
    return np.ascontiguousarray(np.clip(g[:, frames].transpose(1, 0, 2), *DEVIATION_DB), dtype=np.float32)


def _features_compiled(env: np.ndarray, power: np.ndarray, background: np.ndarray, n_fft: int,
                       idx: np.ndarray, strengths: np.ndarray, snr: np.ndarray, lag: int,
                       version: int, strongest: float, before: int = BEFORE) -> Features:
    """:func:`features` by the compiled loops of ``kernels.py``: the band groups' sums (as
    ``reduceat`` adds them: first row plus numpy's pairwise sum of the rest), the patch's
    gathers and the scalars' arithmetic, one pass each, with the same float32 operations.
    Left to numpy: the logarithms (numba's ``log10`` is another implementation, whose
    last bit may differ) and version 2's tail fit (``tail_residual``, float64, a few
    whole-array operations: not where the time goes)."""
    from .kernels import feature_patches, feature_scalars, group_sums, row_median

    edges = np.linspace(0, power.shape[0], BANDS + 1).astype(np.int64)[:-1]
    Pg = group_sums(power, edges)
    Bg = group_sums(np.broadcast_to(background, power.shape), edges)
    eps = 1e-10 * n_fft
    level = 10.0 * np.log10(Pg + Bg + eps)
    floor = 10.0 * np.log10(Bg + eps)
    idx = np.asarray(idx, dtype=np.int64)
    X, F, W = feature_patches(level, floor, env, idx, lag, before, AFTER, version == 2)
    med = row_median(env[None, :])[0, 0]
    mad = 1.4826 * float(row_median(np.abs(env - med)[None, :])[0, 0])
    rel = 20.0 * np.log10(strengths / max(strongest, 1e-30) + 1e-9)
    S = feature_scalars(F, env[idx], med, np.float32(mad), np.float32(mad + 0.05), rel, snr)
    if version == 2:
        R, slope = tail_residual(W, before - lag)
        X = np.concatenate([X, np.transpose(R, (1, 0, 2)).astype(np.float32)], axis=1)
        S = np.concatenate([S, slope.T.astype(np.float32)], axis=1)
    if version == 3:
        R, S3 = template_residual(level, idx, rel, before)
        X = np.concatenate([X, R], axis=1)
        S = np.concatenate([S, S3], axis=1)
    return Features(X, S)


def anchors(idx: np.ndarray, rel: np.ndarray) -> np.ndarray:
    """Which candidates (indices into ``idx``) are strokes version 3 reads the
    take's tail from: within ``ANCHOR_DB`` of the take's strongest (``rel``, dB), and the
    strongest within ``ANCHOR_GAP`` frames (the earlier of equals), so one a stroke."""
    strong = np.flatnonzero(rel >= ANCHOR_DB)
    keep = []
    for k in strong:
        near = strong[np.abs(idx[strong] - idx[k]) <= ANCHOR_GAP]
        if all(rel[j] < rel[k] or (rel[j] == rel[k] and j >= k) for j in near):
            keep.append(k)
    return np.array(keep, dtype=np.int64)


def template_residual(level: np.ndarray, idx: np.ndarray, rel: np.ndarray,
                      before: int = BEFORE) -> tuple[np.ndarray, np.ndarray]:
    """Each band's level above what the drum's other strokes in the take rang like (version 3).

    A rebound under a ringing tail adds energy above the primary's tail; the tail's own
    rises (a buzz that builds, a head's beats, a room's decay) come back after every stroke
    of the same drum at about the same time.  So the take is its own model of the tail: the
    strokes (:func:`anchors`) give each band's level ``d`` frames after their peak, relative
    to the peak, for ``d < TAIL``.  A candidate at least ``MIN_AFTER`` frames after a stroke
    and within ``TAIL`` of it is read against that stroke: the expected level on the patch's
    frames is the stroke's peak level plus the median of the *other* strokes' tails (its own
    tail holds the candidate, if that is a rebound), the residual the level above it (0 on
    frames before the stroke or past the tail).  ``level``: (bands, frames) dB.

    Returns the residual (n, bands, before + AFTER + 1) and three scalars a candidate: the
    time since the stroke as a fraction of ``TAIL`` (1 with no stroke before it), how many
    strokes the median is of (0: none, the residual 0), and the candidate's strength against
    the stroke's (dB).  float32, numpy only (both feature paths run it).
    """
    bands, n = level.shape
    count = len(idx)
    width = before + AFTER + 1
    R = np.zeros((count, bands, width), dtype=np.float32)
    S = np.zeros((count, 3), dtype=np.float32)
    S[:, 0] = 1.0
    a = anchors(idx, rel)
    if len(a) < 2:
        return R, S
    a = a[np.argsort(idx[a], kind="stable")]   # in time order whatever the candidates' order
    peaks = idx[a]
    pos = np.clip(peaks[:, None] + np.arange(TAIL)[None, :], 0, n - 1)
    tails = level[:, pos] - level[:, peaks][:, :, None]                 # (bands, strokes, TAIL)
    prev = np.searchsorted(peaks, idx - MIN_AFTER, side="right") - 1   # the last stroke that far before
    win = np.arange(-before, AFTER + 1)
    medians: dict[int, np.ndarray] = {}
    for i in range(count):
        j = int(prev[i])
        if j < 0 or idx[i] - peaks[j] >= TAIL:
            continue
        if j not in medians:
            medians[j] = np.median(np.delete(tails, j, axis=1), axis=1)  # (bands, TAIL)
        d = idx[i] + win - peaks[j]
        ok = (d >= 0) & (d < TAIL)
        frames = np.clip(idx[i] + win[ok], 0, n - 1)
        R[i][:, ok] = level[:, frames] - (level[:, peaks[j]][:, None] + medians[j][:, d[ok]])
        S[i] = ((idx[i] - peaks[j]) / TAIL, len(a) - 1, rel[i] - rel[a[j]])
    return R, S


def tail_residual(W: np.ndarray, ref: int) -> tuple[np.ndarray, np.ndarray]:
    """Each band's level above the exponential decay of the tail before the reference frame.

    ``W``: levels (dB), (bands, n, T), with the reference frame at ``ref``.  Per band and
    candidate a line (an exponential decay in dB) is fitted by least squares from the
    band's highest level in ``W[..., :ref + 1]`` to the reference; if that is fewer than
    ``MIN_FIT`` frames, or the line rises, the tail is taken as flat at the reference level.
    A rebound adds energy above what the primary's decay alone would give: the residual
    ``W - line`` on the frames after the reference.  Returns (residual (bands, n, T),
    slope (bands, n), dB per frame).
    """
    pre = W[..., :ref + 1]
    j = np.arange(ref + 1, dtype=np.float64)
    start = np.argmax(pre, axis=-1)                               # the tail's peak
    m = (j[None, None, :] >= start[..., None]).astype(np.float64)
    cnt = m.sum(-1)
    jm = (m * j).sum(-1) / cnt
    ym = (m * pre).sum(-1) / cnt
    dj = (j - jm[..., None]) * m
    var = (dj * dj).sum(-1)
    slope = np.where(cnt >= MIN_FIT, (dj * (pre - ym[..., None])).sum(-1) / np.maximum(var, 1e-9), 0.0)
    slope = np.minimum(slope, 0.0)
    # the line passes through the fit's mean, or (flat) through the reference level
    base = np.where(slope < 0.0, ym + slope * (ref - jm), pre[..., ref])
    t = np.arange(W.shape[-1]) - ref
    line = base[..., None] + slope[..., None] * t
    return W - line, slope


def _conv(x: np.ndarray, w: np.ndarray, b: np.ndarray, stride: int = 1) -> np.ndarray:
    """1-D convolution over time, (n, C, T) with (H, C, k) -> (n, H, T'), as torch's Conv1d."""
    v = np.lib.stride_tricks.sliding_window_view(x, w.shape[2], axis=2)[:, :, ::stride]
    return np.einsum("nctk,hck->nht", v, w, optimize=True) + b[None, :, None]


def _conv_compiled(x: np.ndarray, w: np.ndarray, b: np.ndarray, stride: int = 1) -> np.ndarray:
    """:func:`_conv` by the one ``matmul`` that its ``einsum`` comes down to (numpy's
    ``bmm_einsum`` of ``"hck,nctk->nht"``: the C-contiguous ``(H, C * k) @ (C * k, n * T)``),
    with the right operand copied and the bias added by compiled loops (``kernels.py``)
    instead of einsum's transposes, reshapes and temporaries: the same product of the
    same numbers, so the same bits."""
    from .kernels import conv_bias, im2col

    left = np.ascontiguousarray(w).reshape(w.shape[0], -1)
    return conv_bias(np.matmul(left, im2col(x, w.shape[2], stride)), len(x), b)


@lru_cache(maxsize=1)
def _einsum_is_one_matmul() -> bool:
    """True where numpy's ``einsum`` contracts two operands by ``bmm_einsum`` (numpy 2.4 here),
    the product :func:`_conv_compiled` reproduces; an older numpy's ``einsum`` goes through
    ``tensordot`` or its own loops instead, so there the plain :func:`_conv` runs."""
    try:
        from numpy._core import einsumfunc
    except ImportError:  # numpy 1.x
        return False
    return hasattr(einsumfunc, "bmm_einsum")


# what each member of a model has of its own: the network's parameters, the input normalisation
# and (in a model whose members look back unalike) its look-back
MEMBER_KEYS = ("patch_scale", "scalar_mean", "scalar_std", "look_back")


def _member_key(name: str) -> bool:
    return name in MEMBER_KEYS or name[:3] in ("c1_", "c2_", "c3_", "f1_", "f2_")


class OnsetModel:
    """The trained network: ``predict(features) -> (probability, offset in s)`` per candidate.

    A model may be several networks trained alike with other seeds (``members``; a file holds
    member ``i``'s arrays as ``m{i}.NAME``, ``combine`` makes one): its probability and offset
    are then their means per candidate, on the same features (docs/onsets.md, "Two seeds as one
    model").  ``before`` is how far back the features reach (frames; ``BEFORE`` for every shipped
    model); members that look back less (``look_back``) read the last frames of the same patch."""

    def __init__(self, weights: dict[str, np.ndarray]):
        layout = (int(weights["feature_version"]), int(weights["bands"]), int(weights["before"]),
                  int(weights["after"]), int(weights["n_scalars"]))
        version, before = layout[0], layout[2]
        if version not in LAYOUTS or layout != (version, BANDS, before, AFTER, LAYOUTS[version][1]) \
                or not 1 <= before <= MAX_BEFORE:
            raise AudioError(f"onset model was trained for feature layout {layout}, this code makes "
                             f"{(FEATURE_VERSION, BANDS, BEFORE, AFTER, N_SCALARS)} (or an older version's, "
                             f"or a look-back of 1-{MAX_BEFORE} frames); retrain it with scripts/train_onset_model.py")
        #: the features' look-back (frames before the candidate; the patch has ``before + AFTER + 1``)
        self.before = before
        self.version = version
        self.channels, self.n_scalars = LAYOUTS[version]
        count = int(weights.get("members", 1))
        if count < 1 or ("members" in weights and any(f"m{i}.c1_weight" not in weights for i in range(count))):
            raise AudioError(f"onset model says it has {count} members but does not hold their weights")
        prefixes = [""] if "members" not in weights else [f"m{i}." for i in range(count)]
        #: each member's network and input normalisation (float32 arrays by the names ``_predict`` reads)
        self.members = [{k[len(pre):]: np.asarray(v, dtype=np.float32) for k, v in weights.items()
                         if k.startswith(pre) and (pre or "." not in k) and np.issubdtype(np.asarray(v).dtype, np.number)}
                        for pre in prefixes]
        self.w = self.members[0]
        #: each member's own look-back: the last ``look_back + AFTER + 1`` frames of the patch
        self.look_backs = [int(w.pop("look_back", before)) for w in self.members]
        if not all(1 <= b <= before for b in self.look_backs):
            raise AudioError(f"onset model's members look back {self.look_backs} frames, its features {before}")
        if version == 2 and len(set(self.look_backs)) > 1:
            # version 2's tail is fitted over the whole patch before the candidate, so a shorter
            # patch is not the last frames of a longer one (every other version's frames are)
            raise AudioError("onset models of feature version 2 cannot share features with members of other look-backs")
        self.offset_scale = float(weights["offset_scale"])
        # the probability a candidate needs to be kept, chosen with the model (its folds'
        # held-out threshold); ``onsets.min_prob`` set in the config overrides it
        self.min_prob = float(weights.get("min_prob", DEFAULT_MIN_PROB))
        if not 0.0 < self.min_prob < 1.0:
            raise AudioError(f"onset model's min_prob must lie between 0 and 1, got {self.min_prob}")
        self.weights = dict(weights)  # everything the file holds, to save it again (``save``)

    @classmethod
    def load(cls, path: str | Path | None = None) -> "OnsetModel":
        """The model in the file ``path``, or the shipped one of that name (``SHIPPED``; None: the newest)."""
        name = _shipped_file(path)
        try:
            if name is not None:
                with resources.files(__package__).joinpath(name).open("rb") as f:
                    data = dict(np.load(f))
            else:
                data = dict(np.load(path))
        except (OSError, ValueError, KeyError) as e:
            raise AudioError(f"cannot read the onset model {path or MODEL_FILE}: {e}") from e
        return cls(data)

    def save(self, path: str | Path) -> Path:
        """Write the model as an ``.npz`` file that :meth:`load` reads, atomically (never half a file)."""
        from ..fsio import atomic_file

        with atomic_file(path) as f:
            np.savez(f, **self.weights)
        return Path(path)

    def predict(self, f: Features, plain: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Probability and onset offset (s) per candidate.  ``plain=True`` runs the
        convolutions as ``einsum`` (:func:`_conv`, the reference form); the default does the
        same matrix products on operands laid out by compiled copies (:func:`_conv_compiled`),
        which gives the same bits."""
        # a few small matrix products: BLAS threads only cost time here, and much more
        # so with two training processes side by side (benchmarks/bench_onsets_sim.py)
        with _blas().limit(limits=1, user_api="blas"):
            return self._predict(f, plain)

    @classmethod
    def combine(cls, models: list["OnsetModel"]) -> "OnsetModel":
        """One model of several trained alike (the same features, other seeds or look-backs): each
        keeps its network, input normalisation and look-back (``MEMBER_KEYS``); the features reach
        as far back as the longest; the threshold is their mean (a recipe's seeds share one), the
        other records are the first's, the seeds all of theirs."""
        if not models:
            raise AudioError("combine needs at least one onset model")
        if len({(m.version, m.offset_scale) for m in models}) > 1:
            raise AudioError("onset models of other feature versions or offset scales cannot be combined")
        members = [{k: v for k, v in w.items() if _member_key(k)} for m in models for w in m.members]
        looks = [b for m in models for b in m.look_backs]
        out = {k: v for k, v in models[0].weights.items() if "." not in k and not _member_key(k)}
        out.update(members=np.int64(len(members)), min_prob=np.float64(np.mean([m.min_prob for m in models])),
                   before=np.int64(max(looks)))
        if len(set(looks)) > 1:  # only then recorded per member: a model of one look-back is as before
            for w, b in zip(members, looks):
                w["look_back"] = np.int64(b)
        if all("seed" in m.weights for m in models):
            out["member_seeds"] = np.concatenate([np.atleast_1d(m.weights.get("member_seeds", m.weights["seed"]))
                                                  for m in models]).astype(np.int64)
        for i, w in enumerate(members):
            out.update({f"m{i}.{k}": v for k, v in w.items()})
        return cls(out)

    def member(self, i: int) -> "OnsetModel":
        """Member ``i`` as a model of its own (its network; this model's layout and threshold)."""
        meta = {k: v for k, v in self.weights.items()
                if "." not in k and not _member_key(k) and k not in ("members", "member_seeds")}
        meta["before"] = np.int64(self.look_backs[i])
        if "member_seeds" in self.weights:
            meta["seed"] = self.weights["member_seeds"][i]
        return OnsetModel(dict(meta, **{k: v for k, v in self.members[i].items() if _member_key(k)}))

    def _predict(self, f: Features, plain: bool = False) -> tuple[np.ndarray, np.ndarray]:
        if f.patch.shape[2] != self.before + AFTER + 1:
            raise AudioError(f"onset model reads patches of {self.before + AFTER + 1} frames, the features have "
                             f"{f.patch.shape[2]} (candidates(..., before=model.before))")
        if len(self.members) == 1:
            return self._predict_member(self.w, f, plain)
        outs = [self._predict_member(w, f, plain, self.before - b) for w, b in zip(self.members, self.look_backs)]
        return (np.mean([o[0] for o in outs], axis=0, dtype=np.float32),
                np.mean([o[1] for o in outs], axis=0, dtype=np.float32))

    def _predict_member(self, w: dict[str, np.ndarray], f: Features, plain: bool,
                        skip: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """One network on the patch from frame ``skip`` on (a member that looks back less)."""
        x = f.patch[:, :self.channels, skip:] / w["patch_scale"]
        z = (f.scalars[:, :self.n_scalars] - w["scalar_mean"]) / w["scalar_std"]
        conv = _conv if plain or not _einsum_is_one_matmul() else _conv_compiled
        x = np.maximum(conv(x, w["c1_weight"], w["c1_bias"]), 0.0)
        x = np.maximum(conv(x, w["c2_weight"], w["c2_bias"], 2), 0.0)
        x = np.maximum(conv(x, w["c3_weight"], w["c3_bias"], 2), 0.0)
        h = np.concatenate([x.reshape(len(x), -1), z], axis=1)
        h = np.maximum(h @ w["f1_weight"].T + w["f1_bias"], 0.0)
        out = h @ w["f2_weight"].T + w["f2_bias"]
        prob = 1.0 / (1.0 + np.exp(-np.clip(out[:, 0], -50.0, 50.0)))
        return prob, out[:, 1] * self.offset_scale


@lru_cache(maxsize=1)
def _blas() -> ThreadpoolController:
    """The process's thread pools, found once (``threadpool_limits`` searches them on every
    call: 2-3 ms with torch loaded, against 0.04 ms for a limit on the found ones)."""
    return ThreadpoolController()


@lru_cache(maxsize=1)
def default_model() -> OnsetModel:
    """The shipped model, read once."""
    return OnsetModel.load()


def _shipped_file(path: str | Path | None) -> str | None:
    """The package's file of a shipped model's name (``SHIPPED``; ``None`` or ``""``: the
    newest), None for any other path; a name like one that is not one is refused."""
    if path is None or path == "":
        return MODEL_FILE
    if isinstance(path, str) and path.startswith("shipped:"):
        if path not in SHIPPED:
            raise AudioError(f"onsets.model {path!r} is not a shipped onset model ({', '.join(SHIPPED)}, "
                             "or '' for the newest)")
        return SHIPPED[path]
    return None


def is_shipped(path: str) -> bool:
    """Whether ``onsets.model`` = ``path`` names a model of the package (not a file)."""
    return path == "" or path.startswith("shipped:")


def model_for(path: str) -> OnsetModel:
    """The model of ``onsets.model``: the shipped one for ``""`` (or a shipped one by its name,
    ``SHIPPED``), else the file ``path`` (one calibrated on a drum by ``zrob calibrate
    --onsets``), read once per version of the file."""
    name = _shipped_file(path)
    if name == MODEL_FILE:
        return default_model()
    if name is not None:
        return _shipped_model(path)
    return _model_file(*_file_version(path))


@lru_cache(maxsize=len(SHIPPED))
def _shipped_model(name: str) -> OnsetModel:
    """An older shipped model by its ``SHIPPED`` name, read once."""
    return OnsetModel.load(name)


def shipped_name(digest: str) -> str | None:
    """The ``SHIPPED`` name of the shipped model whose file has this SHA-256, or None."""
    return next((k for k, v in SHIPPED.items() if _shipped_digest(v) == digest), None)


def _file_version(path: str) -> tuple[str, int, int]:
    """``(resolved path, mtime ns, size)`` of an ``onsets.model`` file: the key under which
    what is read from it is cached, so a file written again is read again."""
    p = Path(path).expanduser()
    try:
        st = p.stat()
    except OSError as e:
        raise AudioError(f"onsets.model {path!r} cannot be read ({e.strerror or e}); "
                         "make one with zrob calibrate --onsets, or set onsets.model to ''") from None
    return str(p.resolve()), st.st_mtime_ns, st.st_size


@lru_cache(maxsize=4)
def _model_file(path: str, mtime_ns: int, size: int) -> OnsetModel:
    return OnsetModel.load(path)


def model_digest(path: str = "") -> str:
    """SHA-256 (hex) of the onset model file of ``onsets.model`` (``""``: the shipped one).

    A run records it (``run.json``, ``onset_model``): its rewards come from that detector, so
    resuming it or keeping it in a sweep with another one would mix two detectors' rewards."""
    name = _shipped_file(path)
    if name is not None:
        return _shipped_digest(name)
    return _file_digest(*_file_version(path))


@lru_cache(maxsize=len(SHIPPED))
def _shipped_digest(name: str = MODEL_FILE) -> str:
    import hashlib

    return hashlib.sha256(resources.files(__package__).joinpath(name).read_bytes()).hexdigest()


@lru_cache(maxsize=4)
def _file_digest(path: str, mtime_ns: int, size: int) -> str:
    import hashlib

    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as e:
        raise AudioError(f"onsets.model {path!r} cannot be read ({e.strerror or e})") from None


def decision_threshold(min_prob: float | None, model: OnsetModel) -> float:
    """The probability a candidate needs: ``onsets.min_prob`` if the config sets one, else the
    model's own (``OnsetModel.min_prob``)."""
    return model.min_prob if min_prob is None else min_prob


def vote(times: np.ndarray, prob: np.ndarray, strengths: np.ndarray,
         group: float = GROUP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge candidates' predicted onset times closer than ``group`` (chained) into one onset each.

    Returns per onset: the time predicted by its most confident candidate, the summed
    probability of its candidates (its votes) and the largest strength among them.
    """
    if len(times) == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    order = np.argsort(times, kind="stable")
    t, p, s = times[order], prob[order], strengths[order]
    starts = np.concatenate([[0], np.nonzero(np.diff(t) >= group)[0] + 1])
    ends = np.concatenate([starts[1:], [len(t)]])
    best = np.array([a + int(np.argmax(p[a:b])) for a, b in zip(starts, ends)])
    votes = np.add.reduceat(p, starts)
    return t[best], votes, np.maximum.reduceat(s, starts)
