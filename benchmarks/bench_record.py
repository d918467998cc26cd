"""What recording every take (zrob_imrl.data.TakeRecorder) adds to a take.

    python benchmarks/bench_record.py [--takes 200] [--steps 25]

Simulated takes of a real pattern are played once; then the same loop runs with and
without the recorder, interleaved episode by episode:

- hand-over: the time the training loop spends in ``TakeRecorder.add`` (a copy and a
  queue put; the FLAC and Parquet writes happen on the recorder's own thread);
- end of episode: ``TakeRecorder.end_episode`` (waits for the writer, fsyncs the
  episode's files and merges them) once per episode, before the checkpoint, between
  takes;
- loop time per take with and without recording (the writer thread competes for the
  CPU on a small machine; this is the whole cost as the loop sees it).

Target (issue 15): under 2 ms added per take (median and p99 of the hand-over, and
the median added loop time), never on the streaming thread (the recorder has a thread
of its own; a CAN take streams on the driver's thread).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
TARGET_MS = 2.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--takes", type=int, default=200)
    ap.add_argument("--steps", type=int, default=25, help="takes per episode")
    ap.add_argument("--pace", type=float, default=0.0, metavar="S",
                    help="idle seconds after each take, as on a real rig where a take lasts "
                         "about 1.3 s and the loop waits for it (default 0: the CPU-bound simulated loop)")
    args = ap.parse_args(argv)

    from zrob_imrl import load_config
    from zrob_imrl.data import TakeRecorder, read_takes
    from zrob_imrl.env import DrumEnv

    cfg = load_config(None, ["sim.jitter=0.002", "sim.param_noise=0.02"])
    env = DrumEnv(cfg, midi=ROOT / "midi" / "straight_eighths.mid")
    rng = np.random.default_rng(0)
    results = []
    for _ in range(min(args.takes, 50)):  # the takes handed over (played once, reused)
        a = rng.uniform(-1, 1, 4).astype(np.float32)
        res = env.evaluate(a)
        results.append(res)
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

    def work() -> float:
        """Stand-in for the rest of a take on the loop's thread: detection on a take's audio."""
        from zrob_imrl.audio.onsets import detect_onsets

        t = time.perf_counter()
        res = results[0]
        detect_onsets(res.take.audio, res.take.sr, cfg)
        return time.perf_counter() - t

    handover, end_ep, with_rec, without = [], [], [], []
    with tempfile.TemporaryDirectory() as d:
        rec = TakeRecorder(d, cfg.arm_names)
        episodes = max(1, args.takes // args.steps)
        i = 0
        for ep in range(1, episodes + 1):
            for st in range(1, args.steps + 1):
                t = time.perf_counter()
                work()
                without.append(time.perf_counter() - t)
                t = time.perf_counter()
                work()
                t1 = time.perf_counter()
                res = results[i % len(results)]
                rec.add(row(i, ep, st), res.take.audio, res.take.sr, res.take.t0)
                t2 = time.perf_counter()
                handover.append(t2 - t1)
                with_rec.append(t2 - t)
                i += 1
                if args.pace:
                    time.sleep(args.pace)
            t = time.perf_counter()
            rec.end_episode(ep)
            end_ep.append(time.perf_counter() - t)
        rec.close()
        n = read_takes(d).num_rows
        size = sum(p.stat().st_size for p in Path(d).rglob("*") if p.is_file())

    ms = lambda x: 1e3 * float(x)  # noqa: E731
    h_med, h_p99 = ms(np.median(handover)), ms(np.percentile(handover, 99))
    e_med = ms(np.median(end_ep))
    added = ms(np.median(with_rec) - np.median(without))
    print(f"{n} takes recorded ({episodes} episodes of {args.steps}), {size / n / 1e3:.0f} kB per take on disk, "
          f"{'CPU-bound loop' if not args.pace else f'{args.pace:g} s idle after each take'}")
    print(f"hand-over on the loop's thread   median {h_med:6.3f} ms   p99 {h_p99:6.3f} ms")
    print(f"end of episode (at the checkpoint, between takes: fsync and merge)  median {e_med:6.1f} ms "
          f"per episode, {e_med / args.steps:.2f} ms per take")
    print(f"loop time per take               without {ms(np.median(without)):7.2f} ms   "
          f"with {ms(np.median(with_rec)):7.2f} ms   added {added:+6.2f} ms (medians)")
    ok = h_med < TARGET_MS and h_p99 < TARGET_MS and added < TARGET_MS
    print(f"target: under {TARGET_MS:g} ms added to a take (hand-over median and p99, added loop time): "
          f"{'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
