"""What recording every take (zrob_imrl.data.TakeRecorder) adds to a take.

    python benchmarks/bench_record.py [--takes 200] [--steps 25] [--pace S]

Simulated takes of a real pattern are played once; then the loop runs episodes with and
without the recorder, alternating episode by episode.  Each take does a stand-in for
the rest of a take on the loop's thread (onset detection on a take's audio), then:

- with recording: a no-op hand-over (a call with the same arguments that does nothing)
  and the real ``TakeRecorder.add``, each timed by the same timer, side by side;
- without recording: the no-op hand-over only.

Both timers are read as wall time (what the loop sees, including the machine's own
scheduling noise: on a loaded 2-core box a thread can be preempted for milliseconds
anywhere) and as the loop thread's CPU time (``time.thread_time``).  The no-op's p99 is
that noise floor; a hand-over whose p99 stays at it adds nothing of its own.

End of episode: ``TakeRecorder.end_episode`` once per episode, before the checkpoint,
between takes.  Recorder CPU per take: what the writer process (FLAC, Parquet) and the
feeder thread (pickling, pipe writes) spend off the loop's thread, as a simulated run
pays it on a shared machine.

Target (issue 15): under 2 ms per take on the loop's thread, median and p99 of the
hand-over; never on the streaming thread (the writer is a process of its own; a CAN
take streams on the driver's thread).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
TARGET_MS = 2.0


class NoOp:
    """A hand-over that does nothing: the timer's and the machine's own floor."""

    def add(self, row, audio=None, sr=0, t0=0.0, telemetry=None) -> None:
        return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--takes", type=int, default=200, help="takes recorded (as many again without)")
    ap.add_argument("--steps", type=int, default=25, help="takes per episode")
    ap.add_argument("--pace", type=float, default=0.0, metavar="S",
                    help="idle seconds after each take, as on a real rig where a take lasts "
                         "about 1.3 s and the loop waits for it (default 0: the CPU-bound simulated loop)")
    args = ap.parse_args(argv)

    from zrob_imrl import load_config
    from zrob_imrl.audio.onsets import detect_onsets
    from zrob_imrl.data import TakeRecorder, read_takes
    from zrob_imrl.env import DrumEnv

    cfg = load_config(None, ["sim.jitter=0.002", "sim.param_noise=0.02"])
    env = DrumEnv(cfg, midi=ROOT / "midi" / "straight_eighths.mid")
    rng = np.random.default_rng(0)
    results = [env.evaluate(rng.uniform(-1, 1, 4).astype(np.float32)) for _ in range(min(args.takes, 50))]
    env.close()

    def row(i: int, ep: int, st: int) -> dict:
        res = results[i % len(results)]
        d = {"episode": ep, "step": st, "take": i, "rig": "sim", "action": [float(x) for x in res.action],
             "onset_times": [float(t) for t in res.onsets.times],
             "onset_strengths": [float(x) for x in res.onsets.strengths], "r_ext": res.r_ext, "r_int": 0.0,
             "r": res.r_ext, "extra": len(res.match.extra), "missed": res.match.missed,
             "latency": cfg.audio.latency, "t0": res.take.t0, "sr": res.take.sr, "retakes": 0,
             "hit_times": [h.time for h in res.take.hits], "hit_arms": [h.arm for h in res.take.hits]}
        d["strokes"] = [{"arm": s.arm, "time": s.time, "f": s.f, "A": s.A, "B": s.B, "velocity": s.velocity}
                        for s in res.plan.strokes]
        return d

    wall, cpu = time.perf_counter, time.thread_time
    t = {k: [] for k in ("real", "real_cpu", "noop_rec", "noop_rec_cpu", "noop", "noop_cpu",
                         "loop_with", "loop_without", "loop_with_cpu", "loop_without_cpu", "end_ep", "end_ep_cpu")}
    noop = NoOp()

    def timed(target, r, res, key) -> None:
        c, w = cpu(), wall()
        target.add(r, res.take.audio, res.take.sr, res.take.t0)
        w1, c1 = wall(), cpu()
        t[key].append(w1 - w)
        t[key + "_cpu"].append(c1 - c)

    episodes = max(1, args.takes // args.steps)
    with tempfile.TemporaryDirectory() as d:
        rec = TakeRecorder(d, cfg.arm_names)
        i = 0
        for ep in range(1, 2 * episodes + 1):
            recording = ep % 2 == 1
            for st in range(1, args.steps + 1):
                res = results[i % len(results)]
                r = row(i, (ep + 1) // 2, st)
                w, c = wall(), cpu()
                detect_onsets(results[0].take.audio, results[0].take.sr, cfg)  # the rest of a take
                timed(noop, r, res, "noop_rec" if recording else "noop")
                if recording:
                    timed(rec, r, res, "real")
                    i += 1
                key = "loop_with" if recording else "loop_without"
                t[key].append(wall() - w)
                t[key + "_cpu"].append(cpu() - c)
                if args.pace:
                    time.sleep(args.pace)
            if recording:
                w, c = wall(), cpu()
                rec.end_episode((ep + 1) // 2)
                t["end_ep"].append(wall() - w)
                t["end_ep_cpu"].append(cpu() - c)
        rec.close()
        stats = rec.stats()
        n = read_takes(d).num_rows
        size = sum(p.stat().st_size for p in Path(d).rglob("*") if p.is_file())

    def ms(key: str, q: float = 50) -> float:
        return 1e3 * float(np.percentile(t[key], q))

    print(f"{n} takes recorded ({episodes} episodes of {args.steps}, alternating with as many without), "
          f"{size / n / 1e3:.0f} kB per take on disk, "
          f"{'CPU-bound loop' if not args.pace else f'{args.pace:g} s idle after each take'}")
    print("hand-over on the loop's thread (ms)        wall median    wall p99   CPU median     CPU p99")
    for label, key in (("real TakeRecorder.add", "real"), ("no-op, same loop (recording)", "noop_rec"),
                       ("no-op, episodes without recording", "noop")):
        print(f"  {label:<40} {ms(key):9.3f}   {ms(key, 99):9.3f}   {ms(key + '_cpu'):9.3f}   "
              f"{ms(key + '_cpu', 99):9.3f}")
    print(f"  ratio real / no-op (same loop)           {ms('real') / ms('noop_rec'):9.1f}   "
          f"{ms('real', 99) / ms('noop_rec', 99):9.1f}   {ms('real_cpu') / ms('noop_rec_cpu'):9.1f}   "
          f"{ms('real_cpu', 99) / ms('noop_rec_cpu', 99):9.1f}")
    lw, lo = ms("loop_with"), ms("loop_without")
    lw99, lo99 = ms("loop_with", 99), ms("loop_without", 99)
    print(f"loop time per take (wall ms)               median {lo:7.2f} without, {lw:7.2f} with: "
          f"ratio {lw / lo:.3f}, added {lw - lo:+.2f}")
    print(f"                                           p99    {lo99:7.2f} without, {lw99:7.2f} with: "
          f"ratio {lw99 / lo99:.3f}")
    cw, co = ms("loop_with_cpu"), ms("loop_without_cpu")
    print(f"loop thread CPU per take (ms)              median {co:7.2f} without, {cw:7.2f} with: "
          f"ratio {cw / co:.3f}, added {cw - co:+.2f}")
    e = ms("end_ep")
    ec = ms("end_ep_cpu")
    print(f"end of episode (at the checkpoint, between takes: wait for the writer, fsync, merge)  median "
          f"{e:.1f} ms wall, {ec:.1f} ms CPU of the loop's thread per episode ({ec / args.steps:.2f} ms CPU per take)")
    print(f"recorder CPU per take, off the loop's thread: writer process {1e3 * stats['writer_cpu'] / n:.2f} ms, "
          f"feeder thread {1e3 * stats['feeder_cpu'] / n:.2f} ms (a simulated run on a shared machine pays them; "
          f"writer start-up {stats['startup_cpu']:.2f} CPU s once per run)")
    ok = ms("real") < TARGET_MS and ms("real", 99) < TARGET_MS
    print(f"target: hand-over under {TARGET_MS:g} ms per take, median and p99 (wall): "
          f"{'PASS' if ok else 'FAIL'} (median {ms('real'):.3f} ms, p99 {ms('real', 99):.3f} ms; "
          f"the no-op's p99 on this machine now: {ms('noop_rec', 99):.3f} ms)")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
