"""The report of a sweep, from its run directories alone (``zrob sweep --report DIR``).

Writes into the sweep directory:

- ``runs.csv``: one row per run, its outcome (``outcome.evaluate``, cached in ``RUN/eval.json``);
- ``summary.csv``: per pattern and setting, the mean and SD over the finished runs;
- ``settings.csv``: the same per setting, over all its patterns and seeds;
- ``comparisons.csv``: each setting against its baseline on the pairs (pattern, seed)
  both finished: double-stroke runs in each, the exact McNemar test (raw and
  Holm-adjusted over the report's comparisons), the exact sign test on the share of
  notes with a double/triple stroke, and bootstrap 95 % CIs on the differences of the
  means (``zrob_imrl.stats``);
- ``results.md``: all of these as Markdown; and the training figures (Figs. 12-13).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from .stats import bootstrap_ci, holm, mcnemar, sign_test
from .sweep import SweepError, baselines, run_outcome, run_state

#: the numbers of ``outcome.evaluate`` that the report tables hold
METRICS = ("r_first", "r_last", "r_ext_first", "r_ext_last", "f1", "precision", "recall", "extra",
           "multi", "multi_hits", "triple", "triple_hits", "double_run")
#: the per-setting table's numbers (means over runs)
SETTING_METRICS = ("recall", "precision", "f1", "extra", "multi", "multi_hits", "triple", "triple_hits")
#: per-pair differences (setting - baseline) given a bootstrap CI in the comparisons
DIFFERENCES = ("multi", "multi_hits", "recall")
COMPARISON_COLUMNS = ["setting", "baseline", "pairs", "double_runs", "baseline_double_runs", "only_setting",
                      "only_baseline", "p_mcnemar", "p_holm", "sign_pos", "sign_neg", "p_sign",
                      *[f"d_{k}{x}" for k in DIFFERENCES for x in ("", "_lo", "_hi")]]
#: the bootstrap's seed: a report made again gives the same intervals
BOOTSTRAP_SEED = 0


def find_runs(out: Path) -> list[tuple[str, str, int, Path]]:
    """(pattern, setting, seed, path) of every run directory under ``OUT/runs``."""
    found = []
    for p in sorted((out / "runs").glob("*/*/seed-*")):
        if p.is_dir() and p.name[5:].isdigit() and (p / "run.json").exists():
            found.append((p.parent.parent.name, p.parent.name, int(p.name[5:]), p))
    return sorted(found, key=lambda x: (x[0], x[1], x[2]))


def _fmt(values: list[float], digits: int = 3) -> str:
    a = np.array(values, float)
    if len(a) == 0:
        return ""
    return f"{a.mean():.{digits}f} ± {a.std():.{digits}f}" if len(a) > 1 else f"{a.mean():.{digits}f}"


def _csv(rows: list[dict], columns: list[str]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, columns, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def _manifest(out: Path) -> dict:
    try:
        doc = json.loads((out / "sweep.json").read_text())
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def _stats(key: dict, rs: list[dict], metrics: tuple[str, ...]) -> dict:
    """Mean, SD and "mean ± SD" of each metric over the finished runs ``rs``; double-stroke runs counted."""
    done = [r for r in rs if "f1" in r]
    s: dict[str, Any] = {**key, "runs": len(rs), "finished": len(done),
                         "double_runs": sum(bool(r["double_run"]) for r in done)}
    for k in metrics:
        vals = [r[k] for r in done if r.get(k) is not None]
        s[f"{k}_mean"] = float(np.mean(vals)) if vals else ""
        s[f"{k}_sd"] = float(np.std(vals)) if vals else ""
        s[k] = _fmt(vals)
    return s


def compare(rows: list[dict], setting: str, baseline: str) -> dict:
    """``setting`` against ``baseline`` on the (pattern, seed) pairs where both runs are
    finished: double-stroke runs, McNemar and sign tests, bootstrap CIs of the differences."""
    done = {(r["pattern"], r["setting"], r["seed"]): r for r in rows if "f1" in r}
    keys = sorted({(p, n) for p, s, n in done if s == setting} & {(p, n) for p, s, n in done if s == baseline})
    a, b = [done[p, setting, n] for p, n in keys], [done[p, baseline, n] for p, n in keys]
    x, y = [bool(r["double_run"]) for r in a], [bool(r["double_run"]) for r in b]
    m = mcnemar(x, y)
    c: dict[str, Any] = {"setting": setting, "baseline": baseline, "pairs": len(keys), "double_runs": sum(x),
                         "baseline_double_runs": sum(y), "only_setting": m.b, "only_baseline": m.c,
                         "p_mcnemar": m.p}
    d_multi = [r["multi"] - q["multi"] for r, q in zip(a, b)]
    c["sign_pos"], c["sign_neg"], c["p_sign"] = sign_test(d_multi)
    for k in DIFFERENCES:
        if not keys or any(r.get(k) is None for r in a + b):
            c[f"d_{k}"] = c[f"d_{k}_lo"] = c[f"d_{k}_hi"] = ""
            continue
        d = [r[k] - q[k] for r, q in zip(a, b)]
        c[f"d_{k}"] = float(np.mean(d))
        c[f"d_{k}_lo"], c[f"d_{k}_hi"] = bootstrap_ci(d, seed=BOOTSTRAP_SEED)
    return c


def comparisons(rows: list[dict], base: dict[str, str]) -> list[dict]:
    """Every setting with a baseline against it, McNemar p-values Holm-adjusted over them all."""
    settings = list(dict.fromkeys(r["setting"] for r in rows))
    out = [compare(rows, s, base[s]) for s in settings if s in base and base[s] in settings]
    for c, p in zip(out, holm([c["p_mcnemar"] for c in out])):
        c["p_holm"] = p
    return out


def report(out: str | Path, replay: bool = False) -> list[Path]:
    """Tables and figures of the sweep in ``out``, from its run directories alone; plays a
    final policy only for a run without a current ``eval.json`` (or all with ``replay``).
    Returns the paths written."""
    from .plots import plot_training
    from .train import CURVES_FILE, Run, episodic_groups

    out = Path(out)
    runs = find_runs(out)
    if not runs:
        raise SweepError(f"{str(out)!r} holds no sweep runs (OUT/runs/<pattern>/<setting>/seed-<n>)")
    manifest = _manifest(out)
    takes = int(manifest.get("takes", 10))
    rows, windows = [], set()
    for pattern, setting, seed, path in runs:
        info = json.loads((path / "run.json").read_text()) if run_state(path) != "fresh" else {}
        row: dict[str, Any] = {"pattern": pattern, "setting": setting, "seed": seed,
                               "status": info.get("status", "incomplete"),
                               "episodes": f"{info.get('episode', 0)}/{info.get('episodes', '?')}",
                               "intrinsic": info.get("intrinsic"), "path": str(path.relative_to(out))}
        if run_state(path) == "done":
            o = run_outcome(path, takes, replay)
            if not (path / CURVES_FILE).exists():
                Run(path).write_curves()  # a run of an older sweep: what keeping it needs
            row.update({k: o[k] for k in METRICS})
            windows.add(o["window"])
            for arm, p in o["params"].items():
                row[f"f_{arm}"], row[f"A_{arm}"] = p["f"], p["A"]
        rows.append(row)
    arms = sorted({k for r in rows for k in r if k.startswith(("f_", "A_"))}, key=lambda k: (k[2:], k[0] != "f"))
    run_cols = ["pattern", "setting", "seed", "status", "episodes", *METRICS, *arms, "path"]
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["pattern"], r["setting"]), []).append(r)
    summary = [_stats({"pattern": p, "setting": s}, rs, METRICS[:-1]) for (p, s), rs in groups.items()]
    by_setting: dict[str, list[dict]] = {}
    for r in rows:
        by_setting.setdefault(r["setting"], []).append(r)
    settings = [_stats({"setting": s}, rs, SETTING_METRICS) for s, rs in by_setting.items()]
    given = {name: (body or {}).get("baseline") for name, body in (manifest.get("settings") or {}).items()}
    comps = comparisons(rows, baselines(by_setting, given))
    sum_cols = ["pattern", "setting", "runs", "finished", "double_runs",
                *[f"{k}_{x}" for k in METRICS[:-1] for x in ("mean", "sd")]]
    set_cols = ["setting", "runs", "finished", "double_runs", *[f"{k}_{x}" for k in SETTING_METRICS for x in ("mean", "sd")]]
    paths = [out / "runs.csv", out / "summary.csv", out / "settings.csv", out / "comparisons.csv", out / "results.md"]
    paths[0].write_text(_csv(rows, run_cols))
    paths[1].write_text(_csv(summary, sum_cols))
    paths[2].write_text(_csv(settings, set_cols))
    paths[3].write_text(_csv(comps, COMPARISON_COLUMNS))
    paths[4].write_text(_markdown(summary, settings, comps, rows, run_cols, takes, windows))
    figure_groups = {}
    for (pattern, setting), rs in groups.items():
        g = episodic_groups(Run(out / r["path"]) for r in rs if run_state(out / r["path"]) != "fresh")
        if g:
            figure_groups[f"{pattern} {setting}"] = next(iter(g.values()))
    if figure_groups:
        paths += [Path(p) for p in plot_training(out, figure_groups)]
    return paths


def _cell(v: Any, col: str = "") -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}" if col.startswith("p_") else f"{v:.3f}"
    return "" if v is None else str(v)


def _table(cols: list[str], data: list[dict], head: list[str] | None = None) -> list[str]:
    return ["| " + " | ".join(head or cols) + " |", "|" + "---|" * len(cols)] + [
        "| " + " | ".join(_cell(r.get(c, ""), c) for c in cols) + " |" for r in data]


def _ci(c: dict, k: str) -> str:
    if c.get(f"d_{k}") == "":
        return ""
    return f"{c[f'd_{k}']:+.3f} [{c[f'd_{k}_lo']:+.3f}, {c[f'd_{k}_hi']:+.3f}]"


def _markdown(summary: list[dict], settings: list[dict], comps: list[dict], rows: list[dict],
              run_cols: list[str], takes: int, windows: set) -> str:
    window = ", ".join(f"±{1e3 * w:.0f} ms" for w in sorted(windows)) or "the reward's window"
    lines = [f"{takes} takes of each final policy; onsets matched one-to-one to the notes at the reward's "
             f"window ({window}); per run the means over its takes, per row mean ± SD over the finished runs. "
             "r: episodic reward over the first and the last 10 episodes; extra: extra strokes per take; "
             "multi: share of notes with a double/triple stroke (an extra onset 25-120 ms after the note's, "
             "10 ms or more before the next note), multi_hits: the same from the simulator's hits per arm; "
             "triple, triple_hits: share of notes with two or more rebounds; double-stroke run: multi >= 0.2 "
             "with recall >= 0.9.", "", "## Per setting", ""]
    for s in settings:
        s["double"] = f"{s['double_runs']}/{s['finished']}"
    lines += _table(["setting", "runs", "finished", *SETTING_METRICS, "double"], settings,
                    ["setting", "runs", "finished", *SETTING_METRICS, "double-stroke runs"])
    lines += ["", "## Comparisons", "",
              "Each setting against its baseline on the (pattern, seed) pairs where both runs finished. "
              "McNemar: exact, on double-stroke run yes/no (only setting / only baseline: the discordant "
              "pairs), Holm-adjusted over the comparisons below; sign test: exact, on the per-pair "
              "difference of multi (+/-: pairs where the setting has more / fewer); Δ: mean difference "
              "setting - baseline with a paired bootstrap 95 % CI (10 000 resamples).", ""]
    for c in comps:
        c["discordant"] = f"{c['only_setting']} / {c['only_baseline']}"
        c["signs"] = f"{c['sign_pos']} / {c['sign_neg']}"
        for k in DIFFERENCES:
            c[f"ci_{k}"] = _ci(c, k)
    lines += _table(["setting", "baseline", "pairs", "double_runs", "baseline_double_runs", "discordant",
                     "p_mcnemar", "p_holm", "signs", "p_sign", *[f"ci_{k}" for k in DIFFERENCES]], comps,
                    ["setting", "baseline", "pairs", "double-stroke runs", "baseline's", "only setting / only baseline",
                     "McNemar p", "Holm p", "sign +/-", "sign p", *[f"Δ {k}" for k in DIFFERENCES]])
    if not comps:
        lines += ["", "(no setting has a baseline among the settings run)"]
    lines += ["", "## Per pattern and setting", ""]
    lines += _table(["pattern", "setting", "runs", "finished", "double_runs", *METRICS[:-1]], summary)
    lines += ["", "## Every run", ""] + _table([c for c in run_cols if c != "path"], rows)
    return "\n".join(lines) + "\n"
