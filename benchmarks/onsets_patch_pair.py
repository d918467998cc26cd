"""Rules 19-22 of docs/onsets.md: each fold's 24-frame and 48-frame models of one seed as one detector.

The 48-frame fold models (a patch reaching 140 ms before the candidate) are trained by the
benchmark with ``--before 48``, the 24-frame ones (the shipped recipe) without it:

    python benchmarks/bench_onsets.py --workers 1 --recipe 10 --features 4 --train-scenes 240 --epochs 15 \\
        --exclude FluidR3 --models DIR48 --seed S --threshold 0.3 --before 48 --save long.pkl
    # DIR24: the same command without --before
    python benchmarks/onsets_patch_pair.py --long DIR48 --short DIR24 --seed S --threshold 0.36 --save pS.pkl

Each fold's two models are one ``OnsetModel`` (``combine``): the features reach 48 frames back, the
24-frame network reads their last 37 frames, which are its own patch exactly (``--only-short``
gives the 24-frame fold models' own tallies), and their probabilities and offsets are averaged
per candidate. The pair is kept at ``--threshold`` (0.3 in rules 20-21; rule 22 chose 0.36 with
``--min-prob``, which scores further thresholds with the same networks); the report is
``bench_onsets.py``'s, and ``--save`` writes what ``bench_onsets.py --across-seeds`` reads.
(Rules 19-21 ran from a tree whose ``onset_model.BEFORE`` was 48, before models had a look-back
of their own; their 48-frame fold files read the same.)
"""

from __future__ import annotations

import argparse
import glob
import pickle
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_onsets  # noqa: E402
import onset_scenes as S  # noqa: E402
import onsets_loso as L  # noqa: E402

from zrob_imrl.audio import onset_model as M  # noqa: E402
from zrob_imrl.errors import AudioError  # noqa: E402

THRESHOLD = 0.3


def fold_file(folder: str, name: str) -> str | None:
    """The one fold model of ``name`` in a ``--models DIR``, or None."""
    found = glob.glob(str(Path(folder) / f"{name}-*.npz"))
    return found[0] if len(found) == 1 else None


def pair(long: M.OnsetModel | None, short: M.OnsetModel, min_prob: float) -> M.OnsetModel:
    """The two fold models as one (``short`` alone if ``long`` is None), kept at ``min_prob``."""
    model = short if long is None else M.OnsetModel.combine([short, long])
    return M.OnsetModel(dict(model.weights, min_prob=np.float64(min_prob)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--long", required=True, metavar="DIR48", help="--models DIR of the 48-frame fold models")
    ap.add_argument("--short", required=True, metavar="DIR24", help="--models DIR of the 24-frame fold models")
    ap.add_argument("--seed", type=int, required=True, help="their training seed (recorded in --save)")
    ap.add_argument("--save", required=True, metavar="FILE")
    ap.add_argument("--only-short", action="store_true", help="the 24-frame models alone (a check of the patch)")
    ap.add_argument("--threshold", type=float, default=THRESHOLD, help="the main table's min_prob (default %(default)s)")
    ap.add_argument("--min-prob", type=float, nargs="+", default=(), metavar="Q",
                    help="also score these min_prob with the same networks (one line each, kept in --save)")
    own = ap.parse_args(argv)
    thresholds = tuple(own.min_prob)
    if not all(0.0 < q < 1.0 for q in (own.threshold, *thresholds)):
        print("onsets_patch_pair: --threshold and --min-prob must lie between 0 and 1")
        return 2
    # the benchmark's own settings for everything else (test scenes, duration, sources)
    args = bench_onsets.parser().parse_args(["--exclude", "FluidR3", "--threshold", str(own.threshold)])
    installed = S.sources(L.SR)
    names = [n for n in installed if n != "FluidR3"]
    files = {(d, n): fold_file(d, n) for d in (own.short, own.long) for n in names}
    missing = sorted({f"{d} ({n})" for (d, n), f in files.items() if f is None and (d == own.short or not own.only_short)})
    if missing:
        print(f"onsets_patch_pair: not exactly one fold model in {missing[0]}"
              f"{f' and {len(missing) - 1} more' if len(missing) > 1 else ''}")
        return 2
    results = {}
    for name in names:
        try:
            short = M.OnsetModel.load(files[own.short, name])
            long = None if own.only_short else M.OnsetModel.load(files[own.long, name])
            model = pair(long, short, own.threshold)
        except AudioError as exc:
            print(f"onsets_patch_pair: {name}'s fold models: {exc}")
            return 2
        results[name] = L._fold(name, None, args, model.version, installed, False, thresholds, None, given=model)
        print(f"  {name} done ({model.look_backs} frames back)", flush=True)
    with open(own.save, "wb") as f:
        pickle.dump({"results": results, "calibrating": False, "thresholds": thresholds, "threshold": own.threshold,
                     "seed": own.seed, "ensemble": 1 if own.only_short else 2}, f)
    return L.summarize(results, names, False, thresholds, own.threshold)


if __name__ == "__main__":
    sys.exit(main())
