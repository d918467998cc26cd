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
#: the claim's thresholds (docs/experiments.md, "The claim under test"): a setting keeps the
#: MIDI at this mean recall, and has significantly more double-stroke runs than its baseline
#: at this Holm-adjusted McNemar p
CLAIM_RECALL = 0.9
CLAIM_ALPHA = 0.05
#: the README block ``report(..., readme=...)`` rewrites
README_START, README_END = "<!-- experiment:start -->", "<!-- experiment:end -->"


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


def _intrinsic(body: dict, rs: list[dict]) -> bool:
    """Whether a setting trains with the intrinsic reward: its grid entry's ``intrinsic``, else
    its runs' ``run.json`` (a setting is intrinsic when any of its runs is)."""
    if isinstance(body.get("intrinsic"), bool):
        return body["intrinsic"]
    return any(r.get("intrinsic") for r in rs)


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


def verdict(settings: list[dict], comps: list[dict]) -> list[dict]:
    """Per comparison, whether its setting reproduces the paper's claim (docs/experiments.md):
    it trains with the intrinsic reward, its mean recall over its finished runs is >=
    ``CLAIM_RECALL``, and it has more double-stroke runs than its baseline with a
    Holm-adjusted exact McNemar p < ``CLAIM_ALPHA``.  A setting without the intrinsic reward
    that passes the same test (``significant``) shows an effect of the extrinsic reward's
    form, not the claim (change 9); the Holm family is every comparison either way."""
    recall = {s["setting"]: s.get("recall_mean") for s in settings}
    intrinsic = {s["setting"]: s.get("intrinsic") is not False for s in settings}
    out = []
    for c in comps:
        r = recall.get(c["setting"])
        keeps = isinstance(r, float) and r >= CLAIM_RECALL
        more = c["only_setting"] > c["only_baseline"]
        significant = bool(keeps and more and c["p_holm"] < CLAIM_ALPHA)
        has_int = intrinsic.get(c["setting"], True)
        out.append({"setting": c["setting"], "baseline": c["baseline"], "recall": r, "keeps_midi": keeps,
                    "more_double_runs": more, "p_holm": c["p_holm"], "intrinsic": has_int,
                    "significant": significant, "reproduces": significant and has_int})
    return out


def chosen(verdicts: list[dict], comps: list[dict]) -> dict | None:
    """The comparison the examples show: the reproducing setting with the smallest Holm p or,
    if none reproduces, the setting with the intrinsic reward with the most double-stroke runs
    (then the smallest p)."""
    if not comps:
        return None
    by = {c["setting"]: c for c in comps}
    good = [v for v in verdicts if v["reproduces"]]
    if good:
        return by[min(good, key=lambda v: (v["p_holm"], v["setting"]))["setting"]]
    pool = [by[v["setting"]] for v in verdicts if v["intrinsic"]] or comps
    return min(pool, key=lambda c: (-c["double_runs"], c["p_holm"], c["setting"]))


def _example_takes(path: Path) -> list | None:
    """The takes a Fig. 14 of the finished run at ``path`` shows: those its ``eval.json`` keeps
    (``outcome.EXAMPLE_TAKES``; no audio), else ``EXAMPLE_TAKES`` played again from its policy
    (with audio), else None (a kept run evaluated before the examples were kept)."""
    from types import SimpleNamespace

    from .audio.onsets import Onsets
    from .outcome import EXAMPLE_TAKES
    from .play import play

    def onsets(items: list[dict]) -> Onsets:
        return Onsets(np.array([x["time"] for x in items], float), np.array([x["strength"] for x in items], float))

    try:
        kept = json.loads((path / "eval.json").read_text()).get("examples")
    except (OSError, ValueError):
        kept = None
    if kept:
        return [SimpleNamespace(audio=None, onsets=onsets(t["onsets"]), predicted=onsets(t["predicted"])) for t in kept]
    if (path / "policy.pt").exists():
        return play(path, repeat=EXAMPLE_TAKES)[1]
    return None


def _example_seed(rows: list[dict], pattern: str, setting: str, baseline: str, showable) -> int | None:
    """The lowest seed of ``pattern`` where both runs finished and can be shown (``showable``),
    preferring one where the setting's run is a double-stroke run."""
    done = {(r["setting"], r["seed"]): r for r in rows if r["pattern"] == pattern and "f1" in r}
    both = sorted(n for s, n in done if s == setting and (baseline, n) in done)
    both = [n for n in both if showable(done[setting, n]) and showable(done[baseline, n])]
    doubles = [n for n in both if done[setting, n]["double_run"]]
    return (doubles or both or [None])[0]


def examples(out: Path, rows: list[dict], comp: dict) -> tuple[list[Path], dict[str, int]]:
    """Fig. 14 for the chosen comparison: per pattern, the first takes of the final policy of
    the setting's run and of its baseline's on the same seed (``_example_seed``), as
    ``fig14_<pattern>_<setting>.png``.  Returns the paths and each pattern's seed."""
    from .plots import plot_performance
    from .score import load_midi
    from .train import Run

    cache: dict[str, list | None] = {}

    def takes(r: dict) -> list | None:
        if r["path"] not in cache:
            cache[r["path"]] = _example_takes(out / r["path"])
        return cache[r["path"]]

    paths, seeds = [], {}
    for pattern in dict.fromkeys(r["pattern"] for r in rows):
        seed = _example_seed(rows, pattern, comp["setting"], comp["baseline"], lambda r: takes(r) is not None)
        if seed is None:
            continue
        seeds[pattern] = seed
        for setting in (comp["setting"], comp["baseline"]):
            r = next(x for x in rows if (x["pattern"], x["setting"], x["seed"]) == (pattern, setting, seed))
            run = Run.open(out / r["path"])
            pat = load_midi(run.midi, run.cfg)
            kind = "double-stroke run" if r["double_run"] else "no double-stroke run"
            paths.append(plot_performance(out / f"fig14_{pattern}_{setting}.png", takes(r), pat.times, pat.duration,
                                          title=f"{pattern}, {setting}, seed {seed} ({kind})"))
    return paths, seeds


def _comparison_figures(out: Path, rows: list[dict], comp: dict) -> list[Path]:
    """Figs. 12-13 of the chosen comparison: per pattern, its setting and its baseline, means
    with bands over the seeds (``fig12_<setting>-episodic_reward.png``, ...)."""
    from .plots import plot_training
    from .train import Run, episodic_groups

    groups = {}
    for pattern in dict.fromkeys(r["pattern"] for r in rows):
        for setting in (comp["setting"], comp["baseline"]):
            rs = [r for r in rows if (r["pattern"], r["setting"]) == (pattern, setting) and "f1" in r]
            g = episodic_groups(Run(out / r["path"]) for r in rs)
            if g:
                groups[f"{pattern} {setting}"] = next(iter(g.values()))
    return [Path(p) for p in plot_training(out, groups, name=f"fig12_{comp['setting']}")] if groups else []


def report(out: str | Path, replay: bool = False, readme: str | Path | None = None) -> list[Path]:
    """Tables and figures of the sweep in ``out``, from its run directories alone; plays a
    final policy only for a run without a current ``eval.json`` (or all with ``replay``),
    and the Fig. 14 examples' takes.  With ``readme``, rewrites that file's block between
    ``README_START`` and ``README_END`` with the verdict and tables (``readme_block``).
    Returns the paths written."""
    from .plots import plot_training
    from .train import CURVES_FILE, Run, episodic_groups

    out = Path(out)
    if readme is not None:
        _readme_text(Path(readme))  # a README without the block fails before anything is played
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
    grid = {name: body or {} for name, body in (manifest.get("settings") or {}).items()}
    settings = [_stats({"setting": s, "intrinsic": _intrinsic(grid.get(s, {}), rs)}, rs, SETTING_METRICS)
                for s, rs in by_setting.items()]
    given = {name: body.get("baseline") for name, body in grid.items()}
    comps = comparisons(rows, baselines(by_setting, given))
    sum_cols = ["pattern", "setting", "runs", "finished", "double_runs",
                *[f"{k}_{x}" for k in METRICS[:-1] for x in ("mean", "sd")]]
    set_cols = ["setting", "runs", "finished", "double_runs", *[f"{k}_{x}" for k in SETTING_METRICS for x in ("mean", "sd")]]
    paths = [out / "runs.csv", out / "summary.csv", out / "settings.csv", out / "comparisons.csv", out / "results.md"]
    paths[0].write_text(_csv(rows, run_cols))
    paths[1].write_text(_csv(summary, sum_cols))
    paths[2].write_text(_csv(settings, set_cols))
    paths[3].write_text(_csv(comps, COMPARISON_COLUMNS))
    verdicts = verdict(settings, comps)
    paths[4].write_text(_markdown(summary, settings, comps, rows, run_cols, takes, windows, verdicts))
    comp = chosen(verdicts, comps)
    seeds: dict[str, int] = {}
    if comp is not None:
        shown, seeds = examples(out, rows, comp)
        paths += _comparison_figures(out, rows, comp) + shown
    if readme is not None:
        write_readme(Path(readme), readme_block(out, Path(readme), settings, comps, verdicts, rows, comp, windows,
                                                takes, seeds))
        paths.append(Path(readme))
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


def _verdict_lines(settings: list[dict], comps: list[dict], verdicts: list[dict], rows: list[dict]) -> list[str]:
    """The claim's verdict in words: which settings reproduce it, or that none does."""
    done = sum("f1" in r for r in rows)
    lines = []
    if done < len(rows):
        lines += [f"**Provisional: {done} of {len(rows)} runs finished.** The claim is judged on the whole grid."]
    by = {c["setting"]: c for c in comps}
    good = [v for v in verdicts if v["reproduces"]]
    rule = (f"mean recall >= {CLAIM_RECALL} and more double-stroke runs than the baseline, exact McNemar test, "
            f"Holm-adjusted p < {CLAIM_ALPHA}")
    for v in good:
        c = by[v["setting"]]
        lines.append(f"- **`{v['setting']}` reproduces the claim** against `{v['baseline']}` ({rule}): "
                     f"{c['double_runs']} against {c['baseline_double_runs']} double-stroke runs of {c['pairs']} pairs "
                     f"(discordant {c['only_setting']} / {c['only_baseline']}), Holm p = {c['p_holm']:.3g}, "
                     f"recall {v['recall']:.3f}; share of notes with a double/triple stroke "
                     f"{_ci(c, 'multi')} (detected), {_ci(c, 'multi_hits')} (simulator's hits).")
    if not good:
        lines.append(f"- **No setting with the intrinsic reward reproduces the claim** ({rule}).")
        for v in sorted(verdicts, key=lambda v: (v["p_holm"], v["setting"])):
            if not v["intrinsic"]:
                continue
            c = by[v["setting"]]
            why = [w for w, bad in (("recall under the threshold", not v["keeps_midi"]),
                                    ("not more double-stroke runs", not v["more_double_runs"]),
                                    (f"Holm p = {c['p_holm']:.3g}", v["more_double_runs"])) if bad]
            lines.append(f"  - `{v['setting']}` vs `{v['baseline']}`: {c['double_runs']} against "
                         f"{c['baseline_double_runs']} double-stroke runs of {c['pairs']} pairs, recall "
                         f"{v['recall']:.3f}, Δ share of notes with a double/triple stroke {_ci(c, 'multi')}: {', '.join(why)}.")
    for v in verdicts:
        if v["significant"] and not v["intrinsic"]:
            c = by[v["setting"]]
            lines.append(f"- `{v['setting']}` has no intrinsic reward, yet passes the same test against "
                         f"`{v['baseline']}`: {c['double_runs']} against {c['baseline_double_runs']} double-stroke "
                         f"runs of {c['pairs']} pairs (discordant {c['only_setting']} / {c['only_baseline']}), "
                         f"Holm p = {c['p_holm']:.3g}, Δ share of notes with a double/triple stroke "
                         f"{_ci(c, 'multi')}: an effect of the extrinsic reward's form, not the claim.")
    return lines


def _markdown(summary: list[dict], settings: list[dict], comps: list[dict], rows: list[dict],
              run_cols: list[str], takes: int, windows: set, verdicts: list[dict] | None = None) -> str:
    window = ", ".join(f"±{1e3 * w:.0f} ms" for w in sorted(windows)) or "the reward's window"
    lines = [f"{takes} takes of each final policy; onsets matched one-to-one to the notes at the reward's "
             f"window ({window}); per run the means over its takes, per row mean ± SD over the finished runs. "
             "r: episodic reward over the first and the last 10 episodes; extra: extra strokes per take; "
             "multi: share of notes with a double/triple stroke (an extra onset 25-120 ms after the note's, "
             "10 ms or more before the next note), multi_hits: the same from the simulator's hits per arm; "
             "triple, triple_hits: share of notes with two or more rebounds; double-stroke run: multi >= 0.2 "
             "with recall >= 0.9.", ""]
    if verdicts is not None and comps:
        lines += ["## Verdict", "", *_verdict_lines(settings, comps, verdicts, rows), ""]
    lines += ["## Per setting", ""]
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


def _grid_file(out: Path) -> str | None:
    """The grid file a sweep was made from, as its manifest names it (``grid 'PATH'``)."""
    source = str(_manifest(out).get("source", ""))
    return source[6:-1] if source.startswith("grid '") and source.endswith("'") else None


def readme_block(out: Path, readme: Path, settings: list[dict], comps: list[dict], verdicts: list[dict],
                 rows: list[dict], comp: dict | None, windows: set, takes: int, seeds: dict[str, int]) -> str:
    """The README's results: the verdict, the per-setting table with the paired statistics, the
    figures of the chosen comparison, and the commands that make it all again."""
    import os

    # links are read from the file's own folder; the commands are typed where this report is made
    # (the repository root), so a block in docs/ links ../results/... and still says results/...
    here = readme.resolve().parent
    rel = Path(os.path.relpath(out.resolve(), here)).as_posix()
    protocol = Path(os.path.relpath(Path.cwd() / "docs" / "experiments.md", here)).as_posix()
    out_cmd = Path(os.path.relpath(out.resolve(), Path.cwd())).as_posix()
    readme_cmd = Path(os.path.relpath(readme.resolve(), Path.cwd())).as_posix()
    by = {c["setting"]: c for c in comps}
    all_seeds = sorted({r["seed"] for r in rows})
    seed_text = f"seeds {all_seeds[0]}-{all_seeds[-1]}" if all_seeds == list(range(all_seeds[0], all_seeds[-1] + 1)) \
        else "seeds " + ", ".join(map(str, all_seeds))
    window = ", ".join(f"±{1e3 * w:.0f} ms" for w in sorted(windows)) or "the reward's window"
    n_patterns = len({r["pattern"] for r in rows})
    lines = [f"{len(rows)} runs: {n_patterns} patterns x {len(settings)} settings x {len(all_seeds)} {seed_text} "
             f"(`{out_cmd}`); the protocol is [docs/experiments.md]({protocol}). Per setting the mean "
             f"± SD over its runs of each run's mean over {takes} take{'s' * (takes != 1)} of its final policy; onsets matched to the "
             f"notes at {window}.", "", *_verdict_lines(settings, comps, verdicts, rows), ""]
    head = ["setting", "baseline", "finished", "recall", "F1", "extra strokes / take",
            "notes with a double/triple stroke (detected)", "(simulator's hits)", "double-stroke runs",
            "only setting / only baseline", "McNemar p (Holm)", "sign test +/- (p)", "Δ double/triple share [95 % CI]",
            "Δ recall [95 % CI]"]
    table = []
    for s in settings:
        c = by.get(s["setting"])
        table.append({"setting": f"`{s['setting']}`", "baseline": f"`{c['baseline']}`" if c else "",
                      "finished": f"{s['finished']}/{s['runs']}", "recall": s["recall"], "F1": s["f1"],
                      "extra": s["extra"], "multi": s["multi"], "multi_hits": s["multi_hits"],
                      "double": f"{s['double_runs']}/{s['finished']}",
                      "discordant": f"{c['only_setting']} / {c['only_baseline']}" if c else "",
                      "p": f"{c['p_mcnemar']:.3g} ({c['p_holm']:.3g})" if c else "",
                      "sign": f"{c['sign_pos']}/{c['sign_neg']} ({c['p_sign']:.3g})" if c else "",
                      "d_multi": _ci(c, "multi") if c else "", "d_recall": _ci(c, "recall") if c else ""})
    cols = ["setting", "baseline", "finished", "recall", "F1", "extra", "multi", "multi_hits", "double",
            "discordant", "p", "sign", "d_multi", "d_recall"]
    lines += _table(cols, table, head)
    if comp is not None:
        lines += ["", f"Figures of `{comp['setting']}` against `{comp['baseline']}` (the reproducing setting with the "
                  "smallest p or, if none reproduces, the setting with the intrinsic reward with the most "
                  "double-stroke runs): "
                  f"[Figs. 12-13]({rel}/fig12_{comp['setting']}-episodic_reward.png) (means with ±1 SD bands over "
                  f"the seeds), Fig. 14 (the first takes of a final policy, same seed for both; MIDI green, "
                  "detected red, internal-model prediction purple): "
                  + (", ".join(f"[{p}, seed {n}]({rel}/fig14_{p}_{comp['setting']}.png) / [{comp['baseline']}]"
                               f"({rel}/fig14_{p}_{comp['baseline']}.png)" for p, n in seeds.items())
                     or "none (no pair of finished runs keeps its takes or its policy)")
                  + "."]
    grid = _grid_file(out)
    # text, not console: the docs' tests run console blocks, and the first line trains for hours
    lines += ["", "Made again by (from the repository root):", "", "```text"]
    if grid:
        lines.append(f"zrob sweep {grid} --out {out_cmd}     # trains the runs not finished yet")
    lines += [f"zrob sweep --report {out_cmd} --readme {readme_cmd}", "```"]
    return "\n".join(lines) + "\n"


def _readme_text(readme: Path) -> tuple[str, int, int]:
    """``readme``'s text and where its block's contents start and end (SweepError if it has none)."""
    try:
        body = readme.read_text()
    except OSError as exc:
        raise SweepError(f"--readme {str(readme)!r}: {exc.strerror or exc}") from None
    if README_START not in body or README_END not in body or body.index(README_START) > body.index(README_END):
        raise SweepError(f"--readme {str(readme)!r} has no {README_START} ... {README_END} block to fill")
    return body, body.index(README_START) + len(README_START), body.index(README_END)


def write_readme(readme: Path, block: str) -> None:
    """Replace what stands between ``README_START`` and ``README_END`` in ``readme``."""
    body, a, b = _readme_text(readme)
    readme.write_text(body[:a] + "\n" + block + body[b:])
