"""Give a kept sweep run the Fig. 14 takes its eval.json did not keep, by training it again.

A sweep's finished runs are kept in git without their policy (``results/.gitignore``), and
runs evaluated before ``outcome.evaluate`` kept its first takes (``examples``) cannot be
drawn in Fig. 14.  On the simulated rig a run is exactly reproducible from its resolved
``config.yaml`` and ``pattern.mid``, so this trains each given run again in a scratch
directory, evaluates it with the kept number of takes, and checks that every number of
the new ``eval.json`` and the whole ``curves.json`` equal the kept ones.  Only then are
the new run's ``examples`` written into the kept ``eval.json`` (atomically); any
difference is one line on stderr, that run is left as it was and the exit status is 1.

    python scripts/restore_examples.py results/intrinsic-fresh/runs/triplets/surprise/seed-100 [...]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

SKIP = ("path", "examples")  # where the run lies, and what is restored


def restore(run: Path) -> str | None:
    """Train ``run`` again and restore its examples; None when done, else why not."""
    from zrob_imrl.fsio import atomic_write_text
    from zrob_imrl.outcome import evaluate
    from zrob_imrl.train import CURVES_FILE, Run, train

    kept = json.loads((run / "eval.json").read_text())
    if kept.get("examples"):
        return None
    with tempfile.TemporaryDirectory() as tmp:
        midi = Path(tmp) / kept["midi"]  # the kept run's pattern under the name it was given
        midi.write_bytes((run / "pattern.mid").read_bytes())
        again = train(midi=midi, config=run / "config.yaml", quiet=True, run_dir=Path(tmp) / "run")
        new = evaluate(again, int(kept["takes"]))
        again.write_curves()
        differs = sorted(k for k in set(kept) | set(new) if k not in SKIP and kept.get(k) != new.get(k))
        if differs:
            return f"{run}: trained again, it differs from the kept run in {', '.join(differs)}"
        if (again.path / CURVES_FILE).read_bytes() != (run / CURVES_FILE).read_bytes():
            return f"{run}: trained again, its {CURVES_FILE} differs from the kept one"
    atomic_write_text(run / "eval.json", json.dumps({**kept, "examples": new["examples"]}, indent=1) + "\n")
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="finished run directories of a sweep")
    args = ap.parse_args(argv)
    status = 0
    for run in args.runs:
        if not (run / "eval.json").is_file() or not (run / "config.yaml").is_file():
            print(f"{run}: not a finished run (no eval.json or config.yaml)", file=sys.stderr)
            return 2
    for run in args.runs:
        why = restore(run)
        if why:
            print(why, file=sys.stderr)
            status = 1
        else:
            print(f"{run}: examples restored")
    return status


if __name__ == "__main__":
    sys.exit(main())
