"""Training the onset model: labels, the network in torch, and fine-tuning it on one drum.

``scripts/train_onset_model.py`` trains the shipped model from many drums with this code;
``zrob calibrate --onsets`` (``calibrate.calibrate_onsets``) fine-tunes it briefly on the
user's own drum: the rig's recorded single strokes, mixed into scenes of single, double
and triple strokes (:func:`drum_scene`: a rebound is another, softer hit of the same head,
delayed) over the recorded noise floor, labelled by where each copy was placed.

torch is imported only here, inside the functions (inference stays numpy).
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Sequence

import numpy as np

from ..errors import AudioError
from . import onset_model as M

# a candidate belongs to an onset from 12 ms before it to 30 ms after (where its
# envelope peaks: a sharp attack about 10 ms early, a slow rebound up to 20 ms late)
WINDOW = (-0.012, 0.030)
OFFSET_SCALE = 0.01  # the network's offset output is in units of 10 ms
HIDDEN = 32          # channels of the three convolutions
UNITS = 64           # units of the dense layer


def labels(times: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """1 and the offset (s) to its onset for a stroke's candidate, 0 for the others."""
    lab = np.zeros(len(times), dtype=np.float32)
    off = np.zeros(len(times), dtype=np.float32)
    best = np.full(len(times), np.inf)
    centre = (WINDOW[0] + WINDOW[1]) / 2
    for o in truth:
        w = np.nonzero((times >= o + WINDOW[0]) & (times <= o + WINDOW[1]))[0]
        d = np.abs(times[w] - (o + centre))
        closer = d < best[w]
        w = w[closer]
        lab[w], off[w], best[w] = 1.0, o - times[w], d[closer]
    return lab, off


def make_net(channels: int, frames: int, n_scalars: int, hidden: int = HIDDEN, units: int = UNITS):
    """The onset network in torch (as ``OnsetModel`` runs it in numpy): three temporal
    convolutions of ``hidden`` channels (kernel 5, the last two of stride 2), then ``units``
    units with the scalars, two outputs (stroke logit, onset offset in ``OFFSET_SCALE``).
    ``OnsetModel`` reads the sizes from the weights, so a larger network needs no other change."""
    import torch

    class Net(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.c1 = torch.nn.Conv1d(channels, hidden, 5)
            self.c2 = torch.nn.Conv1d(hidden, hidden, 5, stride=2)
            self.c3 = torch.nn.Conv1d(hidden, hidden, 5, stride=2)
            with torch.no_grad():
                n = self.conv(torch.zeros(1, channels, frames)).shape[1]
            self.f1 = torch.nn.Linear(n + n_scalars, units)
            self.f2 = torch.nn.Linear(units, 2)

        def conv(self, x):
            x = torch.relu(self.c1(x))
            x = torch.relu(self.c2(x))
            return torch.relu(self.c3(x)).flatten(1)

        def forward(self, x, z):
            return self.f2(torch.relu(self.f1(torch.cat([self.conv(x), z], 1))))

    return Net()


def fit(net, Xt, St, Yt, Dt, epochs: int, lr: float = 1e-3, weight_decay: float = 1e-4,
        log: Callable[[str], None] | None = None) -> None:
    """Train ``net`` in place: binary cross-entropy on the stroke logit plus a smooth-L1 loss
    on the offset of strokes' candidates, Adam with a cosine schedule, batches of 512; a
    twentieth of the candidates (drawn first) is held out and scored after each epoch."""
    import torch

    opt = torch.optim.Adam(net.parameters(), lr, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs)
    perm = torch.randperm(len(Xt))
    val, tr = perm[: len(Xt) // 20], perm[len(Xt) // 20:]
    for epoch in range(epochs):
        net.train()
        order = tr[torch.randperm(len(tr))]
        for b in range(0, len(order), 512):
            j = order[b:b + 512]
            out = net(Xt[j], St[j])
            pos = Yt[j] > 0
            loss = torch.nn.functional.binary_cross_entropy_with_logits(out[:, 0], Yt[j])
            if pos.any():
                loss = loss + torch.nn.functional.smooth_l1_loss(out[pos, 1], Dt[j][pos])
            opt.zero_grad()
            loss.backward()
            opt.step()
        sched.step()
        if log is None:
            continue
        net.eval()
        with torch.no_grad():
            out = net(Xt[val], St[val])
            guess = (out[:, 0] > 0).float()
            pos = Yt[val] > 0
            tp = float(((guess == 1) & pos).sum())
            mae = float((out[pos, 1] - Dt[val][pos]).abs().mean()) * OFFSET_SCALE * 1e3
        log(f"  epoch {epoch + 1:2d}/{epochs}: held-out candidates: accuracy {float((guess == Yt[val]).float().mean()):.4f}, "
            f"precision {tp / max(1.0, float(guess.sum())):.3f}, recall {tp / max(1.0, float(pos.sum())):.3f}, "
            f"offset error {mae:.2f} ms")


def net_weights(net) -> dict[str, np.ndarray]:
    """The network's parameters under the names ``OnsetModel`` reads (``c1_weight``, ...)."""
    return {k.replace(".", "_"): v.detach().numpy().astype(np.float32) for k, v in net.state_dict().items()}


def model_weights(weights: dict[str, np.ndarray], patch_scale: float, s_mean: np.ndarray, s_std: np.ndarray,
                  version: int, before: int = M.BEFORE, **meta) -> dict:
    """Everything a model file holds: the weights, the input normalisation, the layout (``before``:
    the patch's look-back), ``meta``."""
    return dict(weights, patch_scale=np.float32(patch_scale), scalar_mean=np.asarray(s_mean, np.float32),
                scalar_std=np.asarray(s_std, np.float32), offset_scale=np.float32(OFFSET_SCALE),
                feature_version=version, bands=M.BANDS, before=np.int64(before), after=M.AFTER,
                n_scalars=M.LAYOUTS[version][1], **meta)


def fine_tune(model: M.OnsetModel, X: np.ndarray, S: np.ndarray, Y: np.ndarray, D: np.ndarray,
              epochs: int, lr: float, seed: int = 0, log: Callable[[str], None] | None = None,
              **meta) -> M.OnsetModel:
    """``model`` trained further on the candidates ``(X, S)`` with labels ``Y`` and offsets ``D``
    (s), keeping its input normalisation (so what it learnt of other drums stays in the same
    coordinates).  Deterministic for a given seed and thread count.  A model of several members
    (``OnsetModel.combine``) has each fine-tuned so (member ``i`` with ``seed + i``), and stays one."""
    import torch

    if len(model.members) > 1:
        tuned = [fine_tune(model.member(i), X, S, Y, D, epochs, lr, seed + i, log, **meta)
                 for i in range(len(model.members))]
        return M.OnsetModel.combine(tuned)
    torch.manual_seed(seed)
    w = model.w
    # a member that looks back less than the combined model's features: their last frames
    frames = model.before + M.AFTER + 1
    if X.shape[2] < frames:
        raise AudioError(f"the onset model reads patches of {frames} frames, the candidates have {X.shape[2]}")
    X, S = X[:, :model.channels, X.shape[2] - frames:], S[:, :model.n_scalars]
    net = make_net(model.channels, X.shape[2], model.n_scalars, hidden=len(w["c1_bias"]), units=len(w["f1_bias"]))
    net.load_state_dict({k: torch.tensor(w[k.replace(".", "_")]) for k in net.state_dict()})
    Xt = torch.tensor(X / w["patch_scale"])
    St = torch.tensor((S - w["scalar_mean"]) / w["scalar_std"])
    Yt, Dt = torch.tensor(Y), torch.tensor(D / OFFSET_SCALE)
    fit(net, Xt, St, Yt, Dt, epochs, lr, log=log)
    # the base's decision threshold stays: the fine-tune moves the network toward this drum, the
    # threshold it was chosen at is the base's (``meta`` may set another)
    meta.setdefault("min_prob", np.float64(model.min_prob))
    return M.OnsetModel(model_weights(net_weights(net), float(w["patch_scale"]), w["scalar_mean"],
                                      w["scalar_std"], model.version, model.before, **meta))


def room_ir(sr: int, rng: np.random.Generator, rt60: float = 0.5) -> np.ndarray:
    """A room's impulse response: the direct sound, then exponentially decaying noise from 3 ms
    on (``rt60``: 60 dB of decay), its energy 6 dB under the direct sound's."""
    n = int(rt60 * sr)
    t = np.arange(n) / sr
    ir = rng.standard_normal(n) * np.exp(-6.9 * t / rt60)
    ir[: int(0.003 * sr)] = 0.0          # first reflections after 3 ms
    ir *= 0.5 / np.sqrt(np.sum(ir ** 2))  # reverberant energy 6 dB under the direct sound
    ir[0] = 1.0
    return ir.astype(np.float32)


def servo_click(rng: np.random.Generator, sr: int = 44100) -> np.ndarray:
    """A servo's mechanical click: a 1-6 kHz ring decaying in 0.2-0.8 ms with a little noise, peak 1.

    Loud, sharp and broadband like a stroke's attack, with no drum behind it: the onset
    model must call it no stroke.  The leave-one-source-out benchmark's click scenes and
    clips, and recipes 2-5 of the training scenes, use the same model of a click."""
    t = np.arange(int(0.004 * sr)) / sr
    f, tau = rng.uniform(1500, 6000), rng.uniform(0.0002, 0.0008)
    c = np.sin(2 * np.pi * f * t + rng.uniform(0, 6.3)) + 0.3 * rng.standard_normal(len(t))
    c *= np.exp(-t / tau)
    return (c / np.abs(c).max()).astype(np.float32)


def tail_swells(a: np.ndarray, rng: np.random.Generator, sr: int = 44100) -> np.ndarray:
    """The hit with its tail swelling and ebbing: from 8-15 ms after the onset on, a gain
    that moves linearly in dB between random levels within +-2..6 dB, one every 12-60 ms
    (a ringing head's beats, the wires' buzz building up). The attack is untouched, so
    the rises are 1 dB a millisecond at most where a stroke's attack is tens: not strokes."""
    n = len(a)
    start = int(rng.uniform(0.008, 0.015) * sr)
    step = max(1, int(rng.uniform(0.012, 0.060) * sr))
    depth = rng.uniform(2.0, 6.0)
    knots = start + np.arange(0, n - start + step, step)
    level = rng.uniform(-depth, depth, len(knots))
    level[0] = 0.0
    gain = 10.0 ** (np.interp(np.arange(n), knots, level) / 20.0)  # 0 dB up to the first knot
    return (a * gain).astype(np.float32)


def swell_band(a: np.ndarray, rng: np.random.Generator, sr: int, fc: float, high: bool) -> np.ndarray:
    """The hit with only the part of its spectrum above (``high``) or below ``fc`` Hz swelling
    as in :func:`tail_swells`; the rest of the spectrum, and the first 8 ms, as they were.

    The split is a zero-phase FFT mask with a half-octave raised-cosine crossover, and the
    other part is the hit minus this one, so the two add up to the hit exactly."""
    f = np.fft.rfftfreq(len(a), 1.0 / sr)
    x = np.clip(np.log2(np.maximum(f, 1e-9) / fc) / 0.5 + 0.5, 0.0, 1.0)
    up = 0.5 - 0.5 * np.cos(np.pi * x)  # 0 below fc / 2^0.25, 1 above fc * 2^0.25
    part = np.fft.irfft(np.fft.rfft(a.astype(np.float64)) * (up if high else 1.0 - up), len(a)).astype(np.float32)
    swollen = tail_swells(part, rng, sr)
    return (a + (swollen - part)).astype(np.float32)


def band_swells(a: np.ndarray, rng: np.random.Generator, sr: int = 44100) -> np.ndarray:
    """:func:`tail_swells` in one part of the spectrum only: above a crossover of 1.5-6 kHz
    (the wires' buzz building up) or below one of 400-1500 Hz (a head's modes beating),
    half the time each. A stroke, rebound or not, excites the whole spectrum at once; a
    tail's own swings move a part of it (docs/onsets.md, "Band-limited swells"; training recipe 5, and the calibration's scenes)."""
    high = bool(rng.random() < 0.5)
    fc = float(np.exp(rng.uniform(np.log(1500.0), np.log(6000.0)) if high
                      else rng.uniform(np.log(400.0), np.log(1500.0))))
    return swell_band(a, rng, sr, fc, high)


class Drum(NamedTuple):
    """A drum no kit has, made from a recorded hit by :func:`as_drum` (training recipe 10)."""

    speed: float     # playback rate: < 1 a larger, lower drum, > 1 a smaller one
    decay_db: float  # the tail's level change per 100 ms from ``DRUM_TAIL_FROM`` on (dB)
    body_hz: float   # a body resonance's frequency (0: none)
    body_db: float   # its gain (dB)
    body_q: float


# where the decay change begins after the onset (s), and the most it may lift the tail (dB)
DRUM_TAIL_FROM = 0.008
DRUM_TAIL_MAX_DB = 12.0


def new_drum(rng: np.random.Generator, decay: bool = True) -> Drum:
    """A random :class:`Drum`: speed 0.8-1.25 (log-uniform), decay changed by -8..+8 dB per
    100 ms, and on half of them a body resonance at 120-1200 Hz, -8..+8 dB, Q 1.5-6.
    ``decay=False``: the same draws with the decay left as recorded (recipe 11)."""
    speed = float(np.exp(rng.uniform(np.log(0.8), np.log(1.25))))
    drawn = float(rng.uniform(-8.0, 8.0))  # drawn either way: recipe 11 keeps recipe 10's draws
    decay_db = drawn if decay else 0.0
    if rng.random() < 0.5:
        return Drum(speed, decay_db, float(np.exp(rng.uniform(np.log(120.0), np.log(1200.0)))),
                    float(rng.uniform(-8.0, 8.0)), float(rng.uniform(1.5, 6.0)))
    return Drum(speed, decay_db, 0.0, 0.0, 1.0)


def as_drum(a: np.ndarray, pre: int, drum: Drum, sr: int = 44100) -> tuple[np.ndarray, int]:
    """The hit ``a`` (its onset at sample ``pre``) as played on ``drum``: ``(audio, pre)``.

    Resampled by ``drum.speed`` (linear interpolation, as ``onset_scenes._vary``), so that the
    head's modes and the tail's own swings move in frequency and time together; then from
    ``DRUM_TAIL_FROM`` after the onset a gain falling or rising linearly in dB
    (``decay_db`` per 100 ms, at most ``DRUM_TAIL_MAX_DB``): a drum that rings longer or is
    damped; then the body resonance (an RBJ peaking filter). Peak normalised to 1. A rebound
    on a drum whose tail rings longer than every training kit's stands under a tail no kit gave
    (docs/onsets.md, "Drums no kit has")."""
    import scipy.signal as ss

    x = np.asarray(a, dtype=np.float64)
    b = np.interp(np.arange(0.0, len(x) - 1, drum.speed), np.arange(len(x)), x)
    pre = int(round(pre / drum.speed))
    t = (np.arange(len(b)) - pre) / sr - DRUM_TAIL_FROM
    b = b * 10.0 ** (np.minimum(drum.decay_db * np.maximum(t, 0.0) / 0.1, DRUM_TAIL_MAX_DB) / 20.0)
    if drum.body_hz > 0:
        w = 2 * np.pi * drum.body_hz / sr
        g = 10.0 ** (drum.body_db / 40.0)
        alpha = np.sin(w) / (2 * drum.body_q)
        num = np.array([1 + alpha * g, -2 * np.cos(w), 1 - alpha * g])
        den = np.array([1 + alpha / g, -2 * np.cos(w), 1 - alpha / g])
        b = ss.lfilter(num / den[0], den / den[0], b)
    return (b / np.abs(b).max()).astype(np.float32), pre


class SynthSnare(NamedTuple):
    """An electronic snare (training recipe 12): a tone whose pitch falls, and band-passed noise."""

    f0: float           # the tone's final pitch (Hz)
    sweep: float        # how far above it the tone starts (a fraction of f0)
    sweep_tau: float    # the pitch's fall time constant (s)
    tone_tau: float     # the tone's decay time constant (s)
    noise_lo: float     # the noise's band (Hz)
    noise_hi: float
    noise_tau: float    # the noise's decay time constant (s)
    noise_db: float     # the noise's peak against the tone's (dB)
    attack: float       # rise time of both (s)


SYNTH_LENGTH = 0.6  # s, as the recorded hits are cut (onset_scenes.load_samples' max_len)
SYNTH_PRE = 0.002   # s before the onset, as the recorded hits are cut


def new_synth_snare(rng: np.random.Generator) -> SynthSnare:
    """A random :class:`SynthSnare`: tone 150-400 Hz from 0-100 % above, falling in 3-30 ms and
    decaying in 15-150 ms; noise from 1-4 kHz to 6-14 kHz decaying in 20-250 ms, -12..+12 dB
    against the tone; a 0.1-2 ms attack (log-uniform where a range spans a decade)."""
    def log_u(lo: float, hi: float) -> float:
        return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))

    return SynthSnare(log_u(150.0, 400.0), float(rng.uniform(0.0, 1.0)), log_u(0.003, 0.030),
                      log_u(0.015, 0.150), log_u(1000.0, 4000.0), log_u(6000.0, 14000.0),
                      log_u(0.020, 0.250), float(rng.uniform(-12.0, 12.0)), log_u(0.0001, 0.002))


def synth_snare(snare: SynthSnare, rng: np.random.Generator, sr: int = 44100) -> tuple[np.ndarray, int]:
    """One hit of ``snare``: ``(audio, pre)``, its onset at sample ``pre``, peak normalised to 1.

    Each call is another hit of the same drum: the noise and the tone's phase are new.  The
    tone's pitch falls from ``f0 * (1 + sweep)`` to ``f0`` (exponentially, ``sweep_tau``), as a
    drum machine's snare or a tight head's first cycles do; the noise is white noise through a
    4th-order Butterworth band-pass.  Both rise over ``attack`` (a raised cosine) and decay
    exponentially; the last 50 ms fade out, as the recorded hits are cut."""
    import scipy.signal as ss

    n, pre = int(SYNTH_LENGTH * sr), int(SYNTH_PRE * sr)
    t = (np.arange(n) - pre) / sr
    on = t >= 0
    tt = np.maximum(t, 0.0)
    rise = np.where(tt < snare.attack, 0.5 - 0.5 * np.cos(np.pi * tt / snare.attack), 1.0) * on
    f = snare.f0 * (1.0 + snare.sweep * np.exp(-tt / snare.sweep_tau))
    phase = 2 * np.pi * np.cumsum(f) / sr + rng.uniform(0, 2 * np.pi)
    tone = np.sin(phase) * np.exp(-tt / snare.tone_tau)
    hi = min(snare.noise_hi, 0.45 * sr)
    sos = ss.butter(2, [snare.noise_lo, hi], btype="bandpass", fs=sr, output="sos")
    noise = ss.sosfilt(sos, rng.standard_normal(n)) * np.exp(-tt / snare.noise_tau)
    noise *= 10.0 ** (snare.noise_db / 20.0) / max(float(np.abs(noise[on]).max()), 1e-12)
    y = (tone + noise) * rise
    fade = int(0.05 * sr)  # faded out over its last 50 ms, as the recorded hits are cut
    y[-fade:] *= np.linspace(1.0, 0.0, fade)
    return (y / np.abs(y).max()).astype(np.float32), pre


def _add_at(y: np.ndarray, start: int, a: np.ndarray) -> None:
    """``y[start:start + len(a)] += a``, cut at both ends of ``y``."""
    if start < 0:
        a, start = a[-start:], 0
    m = min(len(a), len(y) - start)
    if m > 0:
        y[start:start + m] += a[:m]


def drum_scene(hits: Sequence[np.ndarray], pre: int, noise: Sequence[np.ndarray], rng: np.random.Generator,
               sr: int, duration: float = 3.0, reverb: float = 0.0,
               clicks: float = 0.0, swells: float = 0.0,
               by_level: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A training scene of one drum: ``(audio, onset times, is_rebound)``.

    ``hits``: recorded single strokes, each with its onset at sample ``pre``; ``noise``: recorded
    stretches without strokes (the floor under everything: tiled in random pieces).  Groups of
    1-3 strokes every 150-450 ms; the first with a peak from half the softest recorded hit's to
    twice the loudest's (log-uniform: the rig plays louder than it was heard), each next one 25-90 ms after the previous at 25-70 % of the first (a rebound is another, softer hit
    of the same head: that hit or another, and 1 in 2 of them 0.97-1.03 times as fast) - a
    third of the groups are single strokes, whose tail alone must give no onset.  ``reverb``: the
    fraction of scenes heard through a room of RT60 0.2-0.9 s besides the one recorded (so a
    room's decay stays no stroke for the model).  ``clicks``: the fraction of stroke groups with a
    servo click (:func:`servo_click`) 3-15 ms before them or 100-200 ms after, 10-30 dB under the
    group's first stroke, and half that fraction of scenes that are clicks alone over the floor
    (peaks 0.01-0.5 of the loudest recorded stroke's), so that a fine-tune on one drum does not
    unlearn that a click is no stroke (``docs/onsets.md``, "Self-calibration").  ``swells``: the
    fraction of placed strokes whose tail swells and ebbs in one part of the spectrum
    (:func:`band_swells`, training recipe 5's), so that a fine-tune on the few recordings of one
    drum learns that its tail's own rises are no strokes, not only the rises of the tails it
    heard.  ``by_level``: each placed stroke (rebounds too) is one of the three recorded strokes
    whose recorded peaks lie nearest its level, so a soft stroke sounds like a soft recording
    and a loud one like a loud recording (a drum's timbre changes with how hard it is hit; by
    default any recording is placed at any level).  With ``clicks=0``, ``swells=0`` and
    ``by_level=False`` the scene is drawn as before, from the same random numbers.
    """
    n = int(duration * sr)
    y = np.zeros(n + sr, dtype=np.float32)
    pos = 0
    while pos < n:  # the floor: random stretches of the recorded noise, end to end
        piece = noise[int(rng.integers(len(noise)))]
        a = int(rng.integers(max(1, len(piece) - sr // 10)))
        seg = piece[a:a + int(rng.integers(sr // 10, sr // 2))]
        y[pos:pos + len(seg)] += seg[: len(y) - pos]
        pos += max(1, len(seg))
    times, rebound = [], []
    peaks = np.array([float(np.abs(h).max()) + 1e-12 for h in hits])
    if clicks and rng.random() < 0.5 * clicks:  # clicks alone: loud transients that are no strokes
        t = rng.uniform(0.05, 0.2)
        while t < duration - 0.01:
            level = float(np.exp(rng.uniform(np.log(0.01), np.log(0.5)))) * float(peaks.max())
            _add_at(y, int(t * sr), level * servo_click(rng, sr))
            t += rng.uniform(0.15, 0.5)
        return np.clip(y[:n], -1.0, 1.0), np.zeros(0), np.zeros(0, dtype=bool)
    lo, hi = np.log(0.5 * peaks.min()), np.log(2.0 * peaks.max())

    def nearest(peak: float) -> int:  # one of the three recordings nearest this peak, at random
        near = np.argsort(np.abs(np.log(peaks) - np.log(peak)), kind="stable")[:3]
        return int(near[rng.integers(len(near))])

    t = 0.15 + rng.uniform(0, 0.05)
    while t < duration - 0.35:
        size = int(rng.choice([1, 2, 3]))
        if by_level:
            target = float(np.exp(rng.uniform(lo, hi)))
            i = nearest(target)
            level = target / peaks[i]
        else:
            i = int(rng.integers(len(hits)))
            level = float(np.exp(rng.uniform(lo, hi))) / peaks[i]
        tt, h = t, hits[i]
        for k in range(size):
            lv = level
            if k:
                tt += rng.uniform(0.025, 0.090)
                lv = level * rng.uniform(0.25, 0.70)
                if by_level:
                    j = nearest(lv * peaks[i])
                    h, lv = hits[j], lv * peaks[i] / peaks[j]
                elif rng.random() < 0.5:
                    h = hits[int(rng.integers(len(hits)))]
                if rng.random() < 0.5:
                    r = rng.uniform(0.97, 1.03)
                    h = np.interp(np.arange(0, len(h) - 1, r), np.arange(len(h)), h).astype(np.float32)
            placed = band_swells(h, rng, sr) if swells and rng.random() < swells else h
            start = int(round(tt * sr)) - pre
            m = min(len(placed), len(y) - start)
            y[start:start + m] += lv * placed[:m]
            times.append(tt)
            rebound.append(k > 0)
        if clicks and rng.random() < clicks:  # a servo click just before the stroke, or in the gap
            tc = t - rng.uniform(0.003, 0.015) if rng.random() < 0.6 else tt + rng.uniform(0.1, 0.2)
            _add_at(y, int(round(tc * sr)), level * peaks[i] * 10 ** (-rng.uniform(10, 30) / 20) * servo_click(rng, sr))
        t = tt + rng.uniform(0.15, 0.45)
    y = y[:n]
    if reverb and rng.random() < reverb:  # another room than the calibration's (rooms change)
        import scipy.signal as ss

        y = ss.fftconvolve(y, room_ir(sr, rng, rt60=rng.uniform(0.2, 0.9)))[:n].astype(np.float32)
    return np.clip(y, -1.0, 1.0), np.array(times), np.array(rebound, dtype=bool)


__all__ = ["WINDOW", "OFFSET_SCALE", "labels", "make_net", "fit", "net_weights", "model_weights", "fine_tune",
           "room_ir", "servo_click", "tail_swells", "swell_band", "band_swells", "drum_scene"]
