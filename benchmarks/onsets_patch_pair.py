"""Rules 19-21 of docs/onsets.md: each fold's 24-frame and 48-frame models of one seed as one detector.

The 48-frame patch (140 ms before the candidate) is not in the package; the experiment ran from a
worktree whose ``onset_model.BEFORE`` is 48, the only change:

    git worktree add TREE && sed -i 's/^BEFORE = 24 /BEFORE = 48 /' TREE/src/zrob_imrl/audio/onset_model.py
    cd TREE && PYTHONPATH=src python benchmarks/bench_onsets.py --workers 1 --recipe 10 --features 4 \\
        --train-scenes 240 --epochs 15 --exclude FluidR3 --models DIR48 --seed S --threshold 0.3 --save long.pkl
    # DIR24: the same command from an unchanged tree (the shipped recipe's fold models)
    cd TREE && PYTHONPATH=src python benchmarks/onsets_patch_pair.py --long DIR48 --short DIR24 --seed S --save pS.pkl

The features are then the 48-frame patch; the 24-frame network reads its last 37 frames, which are
the 24-frame patch exactly (``--only-short`` gives the 24-frame fold models' own tallies). Their
probabilities and offsets are averaged per candidate and kept at ``--threshold`` (0.3, rules 20-21;
rule 22 chose its own with ``--min-prob``, which scores further thresholds with the same networks);
the report is ``bench_onsets.py``'s, and ``--save`` writes what ``bench_onsets.py --across-seeds`` reads.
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

LONG, SHORT, THRESHOLD = 48, 24, 0.3


def load(path: str, before: int) -> M.OnsetModel:
    """A fold model trained on a patch of ``before`` frames (the layout check reads the module's)."""
    was, M.BEFORE = M.BEFORE, before
    try:
        return M.OnsetModel.load(path)
    finally:
        M.BEFORE = was


class Pair:
    """The two networks as one: the 24-frame one on the last frames of the 48-frame features."""

    def __init__(self, long: M.OnsetModel | None, short: M.OnsetModel, min_prob: float = THRESHOLD):
        self.long, self.short, self.cut = long, short, LONG - SHORT
        self.version, self.min_prob = short.version, min_prob

    def _short(self, f: M.Features, plain: bool) -> tuple[np.ndarray, np.ndarray]:
        return self.short.predict(M.Features(np.ascontiguousarray(f.patch[:, :, self.cut:]), f.scalars), plain)

    def predict(self, f: M.Features, plain: bool = False) -> tuple[np.ndarray, np.ndarray]:
        pb, ob = self._short(f, plain)
        if self.long is None:
            return pb, ob
        pa, oa = self.long.predict(f, plain)
        two = np.float32(2)  # float32 in, float32 out, as a model's own mean of its members
        return (pa + pb) / two, (oa + ob) / two


def fold_file(folder: str, name: str) -> str | None:
    """The one fold model of ``name`` in a ``--models DIR``, or None."""
    found = glob.glob(str(Path(folder) / f"{name}-*.npz"))
    return found[0] if len(found) == 1 else None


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
    if M.BEFORE != LONG:
        print(f"onsets_patch_pair: run from a tree whose onset_model.BEFORE is {LONG} (this one's is {M.BEFORE})")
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
        short = load(files[own.short, name], SHORT)
        long = None if own.only_short else load(files[own.long, name], LONG)
        results[name] = L._fold(name, None, args, short.version, installed, False, thresholds, None,
                                given=Pair(long, short, own.threshold))
        print(f"  {name} done", flush=True)
    with open(own.save, "wb") as f:
        pickle.dump({"results": results, "calibrating": False, "thresholds": thresholds, "threshold": own.threshold,
                     "seed": own.seed, "ensemble": 1 if own.only_short else 2}, f)
    return L.summarize(results, names, False, thresholds, own.threshold)


if __name__ == "__main__":
    sys.exit(main())
