#!/usr/bin/env python3
"""Write the shipped patterns in midi/ from the readable spec in scripts/patterns.yaml.

    python scripts/make_midi.py            # writes midi/*.mid
    python scripts/make_midi.py --check    # exit 1 if a shipped file differs from the spec
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import yaml

from zrob_imrl.score import write_midi

ROOT = Path(__file__).resolve().parent.parent
PITCH = {"R": 38, "L": 40}  # the default note_map: 38 -> right, 40 -> left
VELOCITY = {"": 90, "!": 120, "soft": 55}


def parse_bar(spec: dict) -> tuple[float, list[tuple[float, int, int]], tuple[int, int], float]:
    """One bar of the spec -> (duration s, [(time s, pitch, velocity)], time signature, qpm)."""
    num, den = (int(x) for x in str(spec["meter"]).split("/"))
    beat = 60.0 / float(spec["bpm"])          # one beat of the denominator
    bar = num * beat
    tokens = str(spec["hits"]).split()
    if len(tokens) != int(spec["grid"]):
        raise ValueError(f"{len(tokens)} tokens for a grid of {spec['grid']}")
    step = bar / len(tokens)
    notes = []
    for i, tok in enumerate(tokens):
        if tok == ".":
            continue
        arm, accent = tok[0], tok[1:]
        vel = VELOCITY["soft"] if arm.islower() else VELOCITY[accent]
        notes.append((i * step, PITCH[arm.upper()], vel))
    # the tempo written to the file is quarter notes per minute
    qpm = float(spec["bpm"]) * 4.0 / den
    return bar, notes, (num, den), qpm


def write_all(spec_path: Path, out_dir: Path) -> list[Path]:
    specs = yaml.safe_load(spec_path.read_text())
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, spec in specs.items():
        bar, notes, ts, qpm = parse_bar(spec)
        path = out_dir / f"{name}.mid"
        write_midi(path, notes, bar, bpm=qpm, time_signature=ts)
        paths.append(path)
    return paths


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "scripts" / "patterns.yaml"))
    ap.add_argument("--out", default=str(ROOT / "midi"))
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    if args.check:
        with tempfile.TemporaryDirectory() as tmp:
            fresh = write_all(Path(args.spec), Path(tmp))
            stale = [p.name for p in fresh if (Path(args.out) / p.name).read_bytes() != p.read_bytes()]
        if stale:
            print("differs from the spec:", ", ".join(stale))
            return 1
        print("midi/ matches the spec")
        return 0
    for p in write_all(Path(args.spec), Path(args.out)):
        print("wrote", p.relative_to(ROOT) if p.is_relative_to(ROOT) else p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
