"""The ``zrob`` command: thin, it parses, loads the config, calls the library, prints.

Every command takes ``--config FILE`` and repeated ``--set dotted.key=value``.  Errors a
user can cause print one line on stderr and exit with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np

from . import __version__
from .config import Config, load_config
from .errors import ZRobError, ZRobWarning
from .memory import hold_freed_memory


class _Parser(argparse.ArgumentParser):
    """argparse that exits with status 2 and one line, as the package's errors do."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _common() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(add_help=False)
    g = p.add_argument_group("config")
    g.add_argument("--config", metavar="FILE", help="YAML config over the defaults")
    g.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                   help="override one config value, e.g. --set train.episodes=20 (repeatable)")
    return p


def _cfg(args: argparse.Namespace) -> Config:
    return load_config(args.config, args.overrides)


def _print_json(doc: object) -> None:
    sys.stdout.write(json.dumps(doc) + "\n")


@contextlib.contextmanager
def _one_line_warnings(command: str):
    """Show the package's warnings as ``zrob CMD: warning: ...``, one line on stderr."""
    with warnings.catch_warnings():
        warnings.simplefilter("default", ZRobWarning)
        shown = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, ZRobWarning):
                text = str(message).replace("\n", " ")
                sys.stderr.write(f"zrob {command}: warning: {text}\n")
            else:
                shown(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield


# ---------------------------------------------------------------------------- commands


def cmd_midi(args: argparse.Namespace) -> int:
    """Show how a MIDI file will be played."""
    from .score import load_midi

    pattern = load_midi(args.file, _cfg(args))
    if args.json:
        _print_json(pattern.to_dict())
        return 0
    print(f"{args.file}: {pattern.duration:.3f} s, {len(pattern.notes)} notes")
    print(f"{'time (s)':>9}  {'vel':>3}  {'note':>4}  arm")
    for n in pattern.notes:
        print(f"{n.time:9.4f}  {n.velocity:3d}  {n.pitch:4d}  {n.arm}")
    return 0


def cmd_config(args: argparse.Namespace) -> int:
    """Print the resolved config as YAML."""
    import yaml

    from .config import to_dict

    sys.stdout.write(yaml.safe_dump(to_dict(_cfg(args)), sort_keys=False))
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    """Algorithm 1 on the configured rig; a run directory that survives crashes."""
    from .errors import ConfigError
    from .train import train

    if args.resume:
        if args.steps is not None:
            raise ConfigError("--steps cannot change with --resume: the run's episodes have "
                              "train.steps steps each (--episodes N may extend the run)")
        given = [flag for flag, value in (("--midi", args.midi), ("--config", args.config),
                                          ("--set", args.overrides), ("--seed", args.seed is not None),
                                          ("--intrinsic", args.intrinsic), ("--runs-dir", args.runs_dir),
                                          ("--pretrain", args.pretrain),
                                          ("--pretrain-episodes", args.pretrain_episodes is not None),
                                          ("--pretrain-buffer", args.pretrain_buffer)) if value]
        if given:
            raise ConfigError("--resume continues a run with its own config and MIDI file; "
                              f"drop {', '.join(given)}")
        run = train(resume=args.resume, episodes=args.episodes, quiet=args.quiet, save_audio=args.save_audio,
                    save_onsets=args.save_onsets)
    else:
        if not args.midi:
            raise ConfigError("zrob train needs --midi FILE (or --resume RUN)")
        sets = list(args.overrides)
        if args.runs_dir:
            sets.append(f"train.runs_dir={args.runs_dir}")
        run = train(midi=args.midi, intrinsic=True if args.intrinsic else None, episodes=args.episodes,
                    steps=args.steps, seed=args.seed, config=args.config, overrides=sets,
                    quiet=args.quiet, save_audio=args.save_audio, save_onsets=args.save_onsets,
                    pretrain=args.pretrain, pretrain_episodes=args.pretrain_episodes,
                    pretrain_buffer=args.pretrain_buffer)
    best = run.best or {}
    print(f"run: {run.path}")
    src = run.info.get("pretrained_from")
    if src:
        print(f"pretrained from: {src['path']} ({src['takes']} takes on rig {src['rig']})")
    if args.resume and args.episodes is not None:
        print(f"episodes: {run.cfg.train.episodes} (train.episodes in its config.yaml and run.json)")
    if best:
        params = ", ".join(f"{a}: f {p['f']:.2f} Hz, A {p['A']:.3f} rad" for a, p in best["params"].items())
        print(f"best r_ext {best['r_ext']:.4f} at episode {best['episode']} step {best['step']} ({params})")
    print(f"play it: zrob play --run {run.path}")
    return 0


def _run_cfg(args: argparse.Namespace, run) -> Config:
    """The run's own config, with --config and --set on top (for example another rig)."""
    return load_config(args.config, args.overrides, base=run.cfg)


def cmd_play(args: argparse.Namespace) -> int:
    """Perform a run's learned action again; report, export, plot."""
    from .play import export_midi, play
    from .train import Run

    run = Run.open(args.run)
    cfg = _run_cfg(args, run)
    pattern, takes = play(run, cfg, midi=args.midi, repeat=args.repeat, action=args.action)
    if args.save_audio:
        from .audio.capture import save_audio

        for i, t in enumerate(takes, 1):
            save_audio(Path(args.save_audio) / f"take_{i:02d}.wav", t.audio, t.sr, t0=t.t0)
    if args.export_midi:
        export_midi(args.export_midi, takes[0], pattern.duration)
    if args.plot:
        from .plots import plot_performance

        plot_performance(args.plot, takes, pattern.times, pattern.duration, title=str(run.path.name))
    if args.json:
        _print_json({"takes": [t.to_dict(pattern, cfg) for t in takes]})
        return 0
    for i, t in enumerate(takes, 1):
        d = t.to_dict(pattern, cfg)
        params = ", ".join(f"{a} f {p['f']:.2f} Hz A {p['A']:.3f} rad" for a, p in d["params"].items())
        te = "n/a" if d["timing_error_ms"] is None else f"{d['timing_error_ms']:.1f} ms"
        print(f"take {i}: {params}")
        print(f"  {len(t.onsets)} onsets for {len(pattern.notes)} notes: timing error {te}, "
              f"extra {t.extra}, missed {t.missed}, r_ext {t.r_ext:.4f} (Eq. 6: {t.r_paper:.6f})")
    for what, path in (("audio", args.save_audio), ("MIDI", args.export_midi), ("plot", args.plot)):
        if path:
            print(f"{what}: {path}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """The paper's Figs. 12 and 13 for any set of runs."""
    from .plots import plot_training, training_plot_dir, training_plot_name
    from .train import Run, episodic_groups

    runs = [Run.open(p) for p in args.runs]
    groups = episodic_groups(runs)
    if not groups:
        raise ZRobError("none of the runs has a complete episode yet")
    dirs = [r.path for r in runs]
    out = args.out if args.out is not None else training_plot_dir(dirs)
    paths = plot_training(out, groups, name=training_plot_name(dirs, groups))
    for p in paths:
        print(f"plot: {p}")
    return 0


def _floats(text: str, what: str) -> list[float]:
    from .errors import ConfigError

    try:
        return [float(x) for x in text.replace(" ", "").split(",") if x != ""]
    except ValueError:
        raise ConfigError(f"{what} must be comma-separated numbers, got {text!r}") from None


def cmd_sim(args: argparse.Namespace) -> int:
    """Play a pattern on the simulated arms with one action (or physical parameters)."""
    from .errors import ConfigError
    from .latent import StrokeParams, action_dim, plan_from_action, plan_from_params
    from .rig import SimRig
    from .score import load_midi

    cfg = _cfg(args)
    pattern = load_midi(args.midi, cfg)
    if args.params is not None:
        values = _floats(args.params, "--params")
        if len(values) != action_dim(cfg):
            raise ConfigError(f"--params needs f,A for each arm ({action_dim(cfg)} values: "
                              f"{', '.join(f'f_{a},A_{a}' for a in cfg.arm_names)}), got {len(values)}")
        params = {a: StrokeParams(values[2 * i], values[2 * i + 1]) for i, a in enumerate(cfg.arm_names)}
        plan = plan_from_params(pattern, params, cfg)
    else:
        plan = plan_from_action(pattern, _floats(args.action, "--action"), cfg)
    take = SimRig(cfg).perform(plan)
    doc = {"hits": [{"time": h.time, "arm": h.arm, "velocity": h.velocity} for h in take.hits],
           "notes": pattern.to_dict()["notes"],
           "strokes": [{"arm": s.arm, "time": s.time, "f": s.f, "A": s.A, "B": s.B} for s in plan.strokes]}
    if args.audio:
        from .audio.capture import save_audio

        save_audio(args.audio, take.audio, take.sr, t0=take.t0)
    if args.plot:
        from .plots import plot_sim

        plot_sim(args.plot, take.telemetry["traces"], take.hits, pattern.times, title=args.midi)
    if args.json:
        _print_json(doc)
        return 0
    f_a = {s.arm: (s.f, s.A) for s in plan.strokes}
    for arm, (f, A) in f_a.items():
        print(f"{arm}: f = {f:.2f} Hz, A = {A:.3f} rad")
    print(f"{len(pattern.notes)} notes, {len(take.hits)} hits")
    print(f"{'time (s)':>9}  {'arm':5}  {'v (m/s)':>7}")
    for h in take.hits:
        print(f"{h.time:9.4f}  {h.arm:5}  {h.velocity:7.2f}")
    for what, path in (("audio", args.audio), ("plot", args.plot)):
        if path:
            print(f"{what}: {path}")
    return 0


def _read_audio(path: str):
    import soundfile as sf

    from .errors import AudioError

    from pathlib import Path

    if not Path(path).is_file():
        raise AudioError(f"audio file {path!r} not found")
    try:
        audio, sr = sf.read(path, dtype="float32", always_2d=True)
    except (RuntimeError, sf.LibsndfileError, OSError) as exc:
        reason = str(exc).splitlines()[0].split(": ")[-1].rstrip(".")
        raise AudioError(f"cannot read audio file {path!r}: {reason}") from None
    if len(audio) == 0:
        raise AudioError(f"audio file {path!r} holds no samples")
    return audio, int(sr)


#: what ``zrob onsets`` says about where the offset came from
OFFSET_SOURCES = {"option": "from --offset", "file": "from the file",
                  "default": "the file does not say; default"}

#: the unit of Onsets.strengths, as printed and plotted
STRENGTH_UNIT = "amplitude, full scale 1"


def _onsets_offset(args: argparse.Namespace) -> tuple[float, str]:
    """Pattern time of the first sample: --offset, else what save_audio stored, else 0."""
    from .audio.capture import audio_t0

    from .errors import ConfigError

    if args.offset is not None:
        if not np.isfinite(args.offset):
            raise ConfigError(f"--offset must be a finite number of seconds, got {args.offset}")
        return float(args.offset), "option"
    t0 = audio_t0(args.audio)
    return (t0, "file") if t0 is not None else (0.0, "default")


def cmd_onsets(args: argparse.Namespace) -> int:
    """Detect onsets in a recording; with --midi, compare them with the pattern."""
    from .audio.onsets import NOISE_FLOOR_DB, detect_onsets, onset_envelope, to_mono, with_noise_floor
    from .reward import match_onsets, matched_reward, paper_reward
    from .score import load_midi

    cfg = _cfg(args)
    audio, sr = _read_audio(args.audio)
    pattern = load_midi(args.midi, cfg) if args.midi else None
    offset, source = _onsets_offset(args)
    onsets = detect_onsets(audio, sr, cfg).shifted(offset)
    # what it heard: a rendered or edited file's digital silence, the learned detector over a floor
    mono = to_mono(audio)
    heard = with_noise_floor(mono, sr) if cfg.onsets.method == "learned" else mono
    floored = heard is not mono
    doc: dict = {"sr": sr, "duration": len(audio) / sr, "offset": offset, "offset_source": source,
                 "strength_unit": STRENGTH_UNIT, "noise_floor": floored, "onsets": onsets.to_list()}
    if pattern is not None:
        m = match_onsets(onsets, pattern, cfg.reward.window)
        doc["notes"] = [{"time": n.time, "velocity": n.velocity, "arm": n.arm,
                         "error_ms": None if np.isnan(e) else float(e * 1e3)}
                        for n, e in zip(pattern.notes, m.errors)]
        doc["timing_error_ms"] = None if np.isnan(m.timing_error_ms) else m.timing_error_ms
        doc["extra"], doc["missed"] = len(m.extra), m.missed
        doc["r_ext"] = {"matched": matched_reward(onsets, pattern, cfg.reward, m),
                        "paper": paper_reward(onsets, pattern, cfg)}
    if args.plot:
        from .plots import plot_onsets

        e = onset_envelope(heard, sr, cfg.onsets)
        plot_onsets(args.plot, mono, sr, onsets.times, e.env, e.hop,
                    pattern.times if pattern else None, offset=offset, title=args.audio,
                    onset_strengths=onsets.strengths, strength_unit=STRENGTH_UNIT)
    if args.json:
        _print_json(doc)
        return 0
    print(f"{args.audio}: {doc['duration']:.3f} s at {sr} Hz, {len(onsets)} onsets")
    print(f"pattern time of the first sample: {offset:.3f} s ({OFFSET_SOURCES[source]})")
    if floored:
        print(f"the file holds digital silence: heard over a noise floor {NOISE_FLOOR_DB:.0f} dB under its peak "
              "(docs/onsets.md, \"Digital silence\")")
    if len(onsets):
        print(f"  {'time (s)':>8}  strength ({STRENGTH_UNIT})")
    for o in doc["onsets"]:
        print(f"  {o['time']:8.4f}  {o['strength']:.3f}")
    if pattern is not None:
        te = "n/a" if doc["timing_error_ms"] is None else f"{doc['timing_error_ms']:.1f} ms"
        print(f"notes {len(pattern.notes)}, missed {doc['missed']}, extra {doc['extra']}, "
              f"mean timing error {te}")
        print(f"r_ext matched {doc['r_ext']['matched']:.4f}, paper (Eq. 6) {doc['r_ext']['paper']:.6f}")
    if args.plot:
        print(f"plot: {args.plot}")
    return 0


def _serial_ports() -> list[dict]:
    """Serial ports pyserial sees (an Arduino shows up as /dev/ttyACM* or COMn)."""
    try:
        from serial.tools import list_ports
    except ImportError:
        return []
    return [{"device": p.device, "description": p.description or "", "hwid": p.hwid or "",
             "manufacturer": p.manufacturer or ""} for p in sorted(list_ports.comports(), key=lambda p: p.device)]


#: python-can interfaces whose detection only looks at local devices and drivers
CAN_DETECT = ("socketcan", "pcan", "kvaser", "gs_usb", "ixxat", "vector", "canalystii")


def _can_interfaces() -> list[dict]:
    """CAN channels python-can detects on this machine (no bus traffic is sent)."""
    import logging
    import warnings

    try:
        import can
    except ImportError:
        return []
    log = logging.getLogger("can")
    level = log.level
    log.setLevel(logging.CRITICAL)   # interfaces without their vendor library complain
    out = []
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for name in CAN_DETECT:
                try:
                    found = can.detect_available_configs(interfaces=[name])
                except Exception:  # noqa: BLE001 - a broken vendor driver must not stop the listing
                    continue
                out += [{"interface": c.get("interface", name), "channel": str(c.get("channel", ""))}
                        for c in found]
    finally:
        log.setLevel(level)
    return out


def cmd_devices(args: argparse.Namespace) -> int:
    """List audio input devices, serial ports and CAN interfaces."""
    from .audio.capture import input_devices
    from .errors import AudioError

    _cfg(args)
    try:
        audio, audio_error = input_devices(), None
    except AudioError as exc:  # no PortAudio: the ports and interfaces are still worth listing
        audio, audio_error = [], str(exc)
    doc = {"audio_inputs": audio, "audio_error": audio_error, "serial_ports": _serial_ports(),
           "can_interfaces": _can_interfaces()}
    if args.json:
        _print_json(doc)
        return 0
    if audio_error:
        print(f"audio inputs: unavailable: {audio_error}")
    else:
        print("audio inputs:" if doc["audio_inputs"] else "audio inputs: none found")
    for d in doc["audio_inputs"]:
        print(f"  {d['index']:3d}  {d['name']}  ({d['channels']} ch, {d['default_samplerate']:.0f} Hz, {d['hostapi']})")
    print("serial ports:" if doc["serial_ports"] else "serial ports: none found")
    for p in doc["serial_ports"]:
        print(f"  {p['device']}  {p['description']}  {p['hwid']}".rstrip())
    print("CAN interfaces:" if doc["can_interfaces"] else
          f"CAN interfaces: none detected (looked for {', '.join(CAN_DETECT)})")
    for c in doc["can_interfaces"]:
        print(f"  --set robot.can.interface={c['interface']} --set robot.can.channel={c['channel']}")
    return 0


def _print_fit(fit, out: str | None) -> int:
    """The per-take residuals and the parameters; the overlay written only for a fit that
    converged (otherwise one error line, exit 2, nothing written)."""
    from .identify import residual_table, write_overlay

    for line in residual_table(fit):
        print(line)
    if not fit.converged:
        sys.stderr.write(f"zrob identify: error: the fit did not converge ({100 * fit.matched:.1f} % of the onsets "
                         f"matched, timing RMS {fit.timing_rms_ms:.2f} ms; needs 90 % and 5 ms); "
                         f"{'nothing written' if out else 'no overlay'}\n")
        return 2
    if out:
        print(f"wrote {write_overlay(fit, out)} (only the fitted keys; load it with --config)")
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    """Fit the simulator's free parameters to recorded takes; write a config overlay."""
    from .identify import identify

    _check_out(args.out)
    fit = identify(args.runs, restarts=args.restarts, evals=args.evals, processes=args.processes,
                   seed=args.seed, progress=None if args.quiet else print)
    return _print_fit(fit, args.out)


def _check_out(out: str | None) -> None:
    from .errors import ConfigError

    if out and Path(out).is_dir():
        raise ConfigError(f"--out {out!r} is a directory; give a file name such as fitted.yaml")


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Perform N identical strokes; report the command -> onset offset and jitter; store it."""
    from .calibrate import calibrate, save_latency
    from .errors import ConfigError
    from .rig import make_rig

    cfg = _cfg(args)
    if args.identify and args.onsets:
        raise ConfigError("--identify and --onsets are two calibrations; run one at a time")
    if args.identify:
        return _calibrate_identify(args, cfg)
    if args.onsets:
        return _calibrate_onsets(args, cfg)
    if args.save and not args.config:
        raise ConfigError("--save writes audio.latency into the --config FILE of the rig; give --config")
    rig = make_rig(cfg)
    try:
        cal = calibrate(rig, cfg, strokes=10 if args.strokes is None else args.strokes, arm=args.arm, f=args.f, A=args.A)
    finally:
        rig.close()
    doc = cal.to_dict()
    doc["set"] = f"--set audio.latency={cal.latency:.6f}"
    if args.save:
        doc["saved"] = str(save_latency(args.config, cal.latency))
    if args.json:
        _print_json(doc)
        return 0
    sd = "n/a" if np.isnan(cal.sd) else f"{1e3 * cal.sd:.2f} ms"
    print(f"rig {cfg.rig}, arm {cal.arm}: {len(cal.offsets)} of {cal.strokes} strokes heard "
          f"({cal.missed} without onset, {cal.bad_takes} bad takes"
          + (f", {cal.late_takes} not timed: the host fell behind at the stroke" if cal.late_takes else "") + ")")
    print(f"offset command -> onset: mean {1e3 * cal.mean:.2f} ms, jitter (SD) {sd}")
    if cal.latency != cal.mean:
        print(f"note: audio.latency must lie in [0, 1] s; the mean is clipped to {cal.latency:.6f} s")
    if args.save:
        print(f"stored audio.latency = {cal.latency:.6f} s in {doc['saved']}")
    else:
        print(f"use it: {doc['set']}  (or --save to store it in the --config file)")
    return 0


def _calibrate_onsets(args: argparse.Namespace, cfg: Config) -> int:
    """Play single strokes, fine-tune the onset model on them, store it beside the config."""
    import torch

    from .calibrate import calibrate_onsets, save_onset_model
    from .errors import ConfigError
    from .rig import make_rig

    if args.out is None and args.config is None:
        raise ConfigError("--onsets stores the model beside the --config FILE of the rig; give --config (or --out FILE)")
    _check_out(args.out)
    out = Path(args.out) if args.out else Path(args.config).with_suffix(".onsets.npz")
    say = None if args.quiet or args.json else (lambda line: print(line, flush=True))
    torch.set_num_threads(cfg.train.threads)
    with make_rig(cfg) as rig:
        cal = calibrate_onsets(rig, cfg, arm=args.arm, soft=16 if args.strokes is None else args.strokes,
                               loud=args.loud, scenes=args.scenes, epochs=args.epochs, seed=args.seed, progress=say)
    value = save_onset_model(cal.model, out, args.config)
    doc = dict(cal.to_dict(), model=str(out), set=f"--set onsets.model={value}", saved=args.config)
    if args.json:
        _print_json(doc)
        return 0
    for name, fig in (("before", cal.before), ("after", cal.after)):
        print(f"{name:6s} on {fig.onsets} onsets of strokes held out ({fig.rebounds} rebounds): F1 {fig.f1:.3f} at +-20 ms, "
              f"rebounds found {fig.rebound_recall:.3f}, extra detections {fig.extra}")
    if cal.after.f1 < cal.before.f1:
        print("note: the calibrated model scores lower than the shipped one on this drum's strokes held out; "
              "play more strokes (--strokes) or keep the shipped model (onsets.model: '')")
    if args.config:
        print(f"wrote {out}; stored onsets.model = {value} in {args.config}")
    else:
        print(f"wrote {out}; use it: {doc['set']}")
    return 0


def _calibrate_identify(args: argparse.Namespace, cfg: Config) -> int:
    """Play the designed takes, record them as a run directory, fit them."""
    from datetime import datetime

    from .calibrate import record_identification
    from .identify import identify
    from .rig import make_rig

    _check_out(args.out)
    run = Path(args.runs_dir) / f"{datetime.now().strftime('%Y%m%d-%H%M%S')}-identify"
    say = None if args.quiet else print
    with make_rig(cfg) as rig:
        record_identification(rig, cfg, run, takes=args.takes, progress=say)
    print(f"recorded {args.takes} takes in {run}")
    fit = identify([run], restarts=args.restarts, evals=args.evals, processes=args.processes, seed=args.seed,
                   progress=say)
    return _print_fit(fit, args.out)


def cmd_check(args: argparse.Namespace) -> int:
    """Check a hardware rig step by step; exit 2 at the first failure (motors safe)."""
    from .check import check_rig

    cfg = _cfg(args)
    show = None if args.json else (lambda step: print(step.line(), flush=True))
    result = check_rig(cfg, on_step=show)
    if args.json:
        _print_json(result.to_dict())
    failed = result.failed
    if failed is not None:
        sys.stderr.write(f"zrob check: error: {failed.name} failed; the motors were commanded safe\n")
        return 2
    if not args.json:
        print(f"all {len(result.steps)} checks passed")
    return 0


def cmd_rescore(args: argparse.Namespace) -> int:
    """Score a run's recorded takes again with the current detector and config."""
    from .rescore import rescore

    res = rescore(args.run, config=args.config, overrides=args.overrides, name=args.name)
    if args.json:
        _print_json(res.to_dict())
        return 0
    print(f"{res.takes} takes rescored: {res.added} onsets added, {res.removed} removed, "
          f"{res.changed_takes} takes changed")
    print(f"{'episode':>7}  {'r_ext before':>12}  {'after':>9}  {'shift':>8}  {'r_int before':>12}  {'after':>9}")
    for e in res.episodes:
        print(f"{e['episode']:7d}  {e['r_ext_before']:12.4f}  {e['r_ext_after']:9.4f}  "
              f"{e['r_ext_after'] - e['r_ext_before']:+8.4f}  {e['r_int_before']:12.4g}  {e['r_int_after']:9.4g}")
    print(f"table: {res.path}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """A grid of runs on Ray (resumable), then its report; --report DIR re-makes the report."""
    from .errors import ConfigError
    from .sweep import load_grid, run_sweep
    from .sweep_report import report

    if args.report:
        if args.grid:
            raise ConfigError("give a grid file to run a sweep, or --report DIR, not both")
        for p in report(args.report, replay=args.replay, readme=args.readme):
            print(f"report: {p}")
        return 0
    if not args.grid:
        raise ConfigError("zrob sweep needs a grid file (GRID.yaml) or --report DIR")
    if args.readme:
        raise ConfigError("--readme goes with --report DIR (the README is written from a finished report)")
    res = run_sweep(load_grid(args.grid), out=args.out, address=args.address, cpus_per_run=args.cpus_per_run,
                    max_concurrent=args.max_concurrent, quiet=args.quiet, config=args.config,
                    overrides=args.overrides, group_seeds=args.group_seeds)
    print(f"sweep: {res.out} ({res.runs} runs: {len(res.skipped)} already finished, "
          f"{len(res.finished)} run now, {len(res.failed)} failed)")
    for p in res.report:
        print(f"report: {p}")
    for key, reason in res.failed:
        print(f"failed: {key}: {reason}", file=sys.stderr)
    if res.failed:
        print(f"zrob sweep: {len(res.failed)} run(s) failed; run the same command again to retry them",
              file=sys.stderr)
        return 1
    return 0


# ------------------------------------------------------------------------------ parser


def _fit_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", metavar="FILE", help="write the fitted keys as a config overlay (YAML); calibrate --onsets: the model file (default: CONFIG.onsets.npz beside the config)")
    p.add_argument("--restarts", type=int, default=4, metavar="N", help="CMA-ES starts (default 4)")
    p.add_argument("--evals", type=int, default=600, metavar="N", help="evaluations per start (default 600)")
    p.add_argument("--processes", type=int, metavar="N", help="worker processes (default: one per core)")
    p.add_argument("--seed", type=int, default=0, help="seed of the starts")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def build_parser() -> argparse.ArgumentParser:
    common = _common()
    parser = _Parser(prog="zrob", description=(
        "Train ZRob drumming robots with intrinsically motivated reinforcement learning. "
        "Runs on the built-in simulated pair unless the config names hardware."))
    parser.add_argument("--version", action="version", version=f"zrob-imrl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("train", parents=[common], help="train the arms on a MIDI pattern (Algorithm 1)")
    p.add_argument("--midi", metavar="FILE", help="the pattern to learn")
    p.add_argument("--intrinsic", action="store_true", help="add the intrinsic reward (r = r_ext + beta r_int)")
    p.add_argument("--episodes", type=int, metavar="N", help="episodes (default train.episodes, 200)")
    p.add_argument("--steps", type=int, metavar="T", help="steps per episode (default train.steps, 25)")
    p.add_argument("--seed", type=int, help="seed of every random source (default: config seed)")
    p.add_argument("--runs-dir", metavar="DIR", help="where run directories go (default train.runs_dir)")
    p.add_argument("--resume", metavar="RUN", help="continue a run directory from its last checkpoint "
                   "(with --episodes N: extend it to N episodes, a finished run too)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--save-audio", action="store_true", help="keep every take as WAV in RUN/audio/")
    p.add_argument("--save-onsets", action="store_true", help="log every take's onsets in metrics.jsonl")
    p.add_argument("--pretrain", metavar="CONFIG_OR_RUN", help="start from a run's networks, or from a run "
                   "first trained on the simulator of CONFIG (e.g. zrob identify's fitted.yaml); docs/sim2real.md")
    p.add_argument("--pretrain-episodes", type=int, metavar="N",
                   help="episodes of the simulator run for a CONFIG source (default 200)")
    p.add_argument("--pretrain-buffer", action="store_true",
                   help="also start from the source's replay buffer (default: only its networks)")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("play", parents=[common], help="perform a learned action again and report")
    p.add_argument("--run", metavar="RUN", required=True, help="a run directory")
    p.add_argument("--midi", metavar="FILE", help="play another pattern (default: the run's)")
    p.add_argument("--repeat", type=int, default=1, metavar="N", help="takes to perform (default 1)")
    p.add_argument("--action", metavar="A1,A2,A3,A4|best", help="a fixed action instead of the policy")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--save-audio", metavar="DIR", help="write each take as DIR/take_NN.wav")
    p.add_argument("--export-midi", metavar="MID", help="write the first take's onsets as a MIDI file")
    p.add_argument("--plot", metavar="PNG", help="the paper's Fig. 14 for these takes")
    p.set_defaults(func=cmd_play)

    p = sub.add_parser("plot", parents=[common], help="the paper's Figs. 12 and 13 for runs")
    p.add_argument("runs", metavar="RUN", nargs="+", help="run directories")
    p.add_argument("--out", metavar="DIR", help=(
        "where the PNGs go (default: the run's directory; for several runs their common parent "
        "directory, e.g. runs/). Files are named after the run (RUN-episodic_reward.png) or, for "
        "several, after their groups, count and a digest of their paths"))
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("midi", parents=[common], help="show how a MIDI file will be played")
    p.add_argument("file", metavar="FILE")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=cmd_midi)

    p = sub.add_parser("sim", parents=[common], help="play a pattern on the simulated arms")
    p.add_argument("--midi", metavar="FILE", required=True)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--action", metavar="A1,A2,A3,A4", default="0,0,0,0",
                   help="action in [-1, 1]^4: f and A of each arm through the exploration range")
    g.add_argument("--params", metavar="F1,A1,F2,A2", help="physical f (Hz) and A (rad) of each arm")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--audio", metavar="WAV", help="write what the microphone heard")
    p.add_argument("--plot", metavar="PNG", help="plot stick angle, gripper angle and hits")
    p.set_defaults(func=cmd_sim)

    p = sub.add_parser("onsets", parents=[common], help="detect onsets in a recording")
    p.add_argument("audio", metavar="AUDIO", help="WAV, FLAC or any file libsndfile reads")
    p.add_argument("--midi", metavar="FILE", help="compare with this pattern: timing errors, rewards")
    p.add_argument("--offset", type=float, default=None, metavar="S",
                   help="pattern time of the first sample (default: what the file says, as zrob "
                        "writes it in every WAV and FLAC; else 0)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--plot", metavar="PNG", help="write the paper's Fig. 9 for this recording")
    p.set_defaults(func=cmd_onsets)

    p = sub.add_parser("devices", parents=[common], help="list audio inputs, serial ports, CAN interfaces")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=cmd_devices)

    p = sub.add_parser("calibrate", parents=[common],
                       help="measure the command -> onset latency and jitter of the rig")
    p.add_argument("--strokes", type=int, metavar="N",
                   help="identical strokes (default 10); with --onsets, soft single strokes (default 16)")
    p.add_argument("--arm", metavar="ARM", help="the arm that plays (default: the first; with --onsets the stiffest)")
    p.add_argument("--f", type=float, metavar="HZ", help="stroke frequency (default: middle of f_range)")
    p.add_argument("--A", type=float, metavar="RAD", help="stroke amplitude (default: middle of A_range)")
    p.add_argument("--save", action="store_true", help="write audio.latency into the --config file")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--identify", action="store_true",
                   help="play designed takes (--takes, a few f and A per arm), record them and fit the simulator")
    p.add_argument("--takes", type=int, default=60, metavar="N", help="with --identify: designed takes (default 60)")
    p.add_argument("--runs-dir", default="runs", metavar="DIR", help="with --identify: where the takes are recorded")
    p.add_argument("--onsets", action="store_true",
                   help="play single strokes and adapt the onset model to this drum; store it beside the --config "
                        "file (or --out FILE) and set onsets.model there")
    p.add_argument("--loud", type=int, default=4, metavar="N", help="with --onsets: loud single strokes (default 4)")
    p.add_argument("--scenes", type=int, default=160, metavar="N",
                   help="with --onsets: training scenes mixed from the strokes (default 160)")
    p.add_argument("--epochs", type=int, default=6, metavar="N", help="with --onsets: fine-tuning epochs (default 6)")
    _fit_options(p)
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("identify", parents=[common],
                       help="fit the simulator's parameters to recorded takes; write a config overlay")
    p.add_argument("runs", metavar="RUN", nargs="+", help="run directories with recorded takes (one rig)")
    _fit_options(p)
    p.set_defaults(func=cmd_identify)

    p = sub.add_parser("check", parents=[common],
                       help="check a hardware rig step by step: link, motors, microphone, a test stroke per arm")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("rescore", parents=[common],
                       help="score a run's recorded takes again with the current detector and config")
    p.add_argument("run", metavar="RUN", help="a run directory with recorded takes (train.record)")
    p.add_argument("--name", metavar="NAME", help="the new table's name (default: date and time)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=cmd_rescore)

    p = sub.add_parser("sweep", parents=[common], help="a grid of runs on Ray (resumable) and its report")
    p.add_argument("grid", metavar="GRID.yaml", nargs="?", help="patterns x settings x seeds (docs/sweep.md)")
    p.add_argument("--out", metavar="DIR", help="the sweep directory (default sweeps/<grid name>)")
    p.add_argument("--address", metavar="ADDR", help="an existing Ray cluster (default: a local one)")
    p.add_argument("--cpus-per-run", type=float, default=1, metavar="N", help="CPUs each run reserves (default 1)")
    p.add_argument("--max-concurrent", type=int, metavar="N",
                   help="at most N tasks (runs, or groups of seeds) at once")
    p.add_argument("--group-seeds", type=int, default=10, metavar="K",
                   help="train up to K seeds of one pattern and setting together in one task, their "
                        "learning batched, each still its own run (default 10; 1: a task per run)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--report", metavar="DIR", help="only re-make the report of the sweep in DIR")
    p.add_argument("--replay", action="store_true", help="with --report: play every final policy again")
    p.add_argument("--readme", metavar="FILE", help="with --report: write the verdict and table into FILE's "
                                                    "<!-- experiment:start --> ... <!-- experiment:end --> block")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("config", parents=[common], help="print the resolved config")
    p.set_defaults(func=cmd_config)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    hold_freed_memory()  # every command that loops over takes reuses their pages (memory.py)
    try:
        with _one_line_warnings(args.command):
            return int(args.func(args) or 0)
    except ZRobError as exc:
        msg = str(exc).replace("\n", " ")
        sys.stderr.write(f"zrob {args.command}: error: {msg}\n")
        return 2
    except KeyboardInterrupt:
        if args.command != "train":  # the trainer has said where its checkpoint is
            sys.stderr.write(f"zrob {args.command}: interrupted\n")
        return 130
    except BrokenPipeError:
        return 0
    except OSError as exc:  # last resort: a file-system error no write site turned into FileError
        if exc.filename is None:  # not about a file (e.g. a device): a bug, keep the traceback
            raise
        from .fsio import reason

        sys.stderr.write(f"zrob {args.command}: error: cannot access {str(exc.filename)!r}: {reason(exc)}\n")
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
