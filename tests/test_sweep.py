"""zrob sweep on local Ray: a 2 x 2 x 2 grid, SIGKILL of the driver and restart, bad grids, the report."""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
ZROB = [sys.executable, "-m", "zrob_imrl"]
GRID = {
    "name": "tiny",
    "patterns": [str(ROOT / "midi" / "straight_eighths.mid"), str(ROOT / "midi" / "triplets.mid")],
    "seeds": [0, 1],
    "episodes": 3,
    "steps": 3,
    "settings": {"ext": {"intrinsic": False}, "int": {"intrinsic": True, "set": ["curiosity.beta=0.5"]}},
    "evaluate": {"takes": 1},
}
KEYS = [f"{p}/{s}/seed-{n}" for p in ("straight_eighths", "triplets") for s in ("ext", "int") for n in (0, 1)]


def write_grid(path: Path, **changes) -> Path:
    path.write_text(yaml.safe_dump({**GRID, **changes}))
    return path


def sweep(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*ZROB, "sweep", *map(str, args)], capture_output=True, text=True, **kw)


def info(run: Path) -> dict | None:
    try:
        return json.loads((run / "run.json").read_text())
    except (OSError, ValueError):
        return None  # not there yet, or being written


def files(run: Path) -> dict[str, tuple[bytes, int]]:
    return {str(p.relative_to(run)): (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(run.rglob("*")) if p.is_file()}


def session_pids(sid: int) -> list[int]:
    """Live processes of the session ``sid`` (the killed driver's Ray processes included)."""
    pids = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                fields = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[3]) == sid and fields[0] not in ("Z", "X"):
                pids.append(int(d))
    return pids


def kill_session(proc: subprocess.Popen) -> None:
    """SIGKILL the driver's process group, then whatever of its session is left (Ray workers)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()
    deadline = time.time() + 30
    while (left := session_pids(proc.pid)) and time.time() < deadline:
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        time.sleep(0.1)
    assert not session_pids(proc.pid), "Ray processes of the killed sweep are still alive"


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """One uninterrupted sweep of the grid, shared by the tests."""
    d = tmp_path_factory.mktemp("ref")
    out = sweep(write_grid(d / "grid.yaml"), "--out", d / "sweep")
    assert out.returncode == 0, out.stderr
    return d / "sweep", out


def test_a_sweep_trains_every_run_and_reports(reference):
    out, proc = reference
    assert "8 runs: 0 already finished, 8 run now, 0 failed" in proc.stdout
    assert "runs done 8/8, running 0, failed 0" in proc.stderr  # the progress display's last state
    for key in KEYS:
        run = out / "runs" / key
        assert info(run)["status"] == "done" and len((run / "metrics.jsonl").read_text().splitlines()) == 9
        cfg = yaml.safe_load((run / "config.yaml").read_text())
        assert cfg["seed"] == int(key[-1]) and cfg["train"]["intrinsic"] == ("/int/" in key)
        assert cfg["curiosity"]["beta"] == (0.5 if "/int/" in key else 1.0)
        assert json.loads((run / "eval.json").read_text())["takes"] == 1
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert [f"{r['pattern']}/{r['setting']}/seed-{r['seed']}" for r in rows] == KEYS
    assert all(r["status"] == "done" and 0 <= float(r["f1"]) <= 1 for r in rows)
    summary = list(csv.DictReader((out / "summary.csv").open()))
    assert [(r["pattern"], r["setting"], r["finished"]) for r in summary] == [
        (p, s, "2") for p in ("straight_eighths", "triplets") for s in ("ext", "int")]
    md = (out / "results.md").read_text()
    assert "| triplets | int | 2 | 2 |" in md and md.count("| done |") == 8
    comps = list(csv.DictReader((out / "comparisons.csv").open()))   # int against ext, the default baseline
    assert [(c["setting"], c["baseline"], c["pairs"]) for c in comps] == [("int", "ext", "4")]
    assert "| int | ext | 4 |" in md and json.loads((out / "sweep.json").read_text())["settings"]["int"]["baseline"] == "ext"
    for line in proc.stdout.splitlines():
        if line.startswith("report: ") and line.endswith(".png"):
            assert Path(line[8:]).stat().st_size > 0


def test_a_finished_sweep_started_again_touches_no_run(reference, tmp_path):
    out, _ = reference
    before = {k: files(out / "runs" / k) for k in KEYS}
    again = sweep(write_grid(tmp_path / "grid.yaml"), "--out", out, "--quiet")
    assert again.returncode == 0, again.stderr
    assert "8 already finished, 0 run now" in again.stdout
    assert {k: files(out / "runs" / k) for k in KEYS} == before


def test_report_is_remade_from_the_run_directories(reference, tmp_path):
    out, _ = reference
    (out / "runs.csv").unlink()
    evals = {k: (out / "runs" / k / "eval.json").stat().st_mtime_ns for k in KEYS}
    rep = subprocess.run([*ZROB, "sweep", "--report", str(out)], capture_output=True, text=True)
    assert rep.returncode == 0, rep.stderr
    assert f"report: {out / 'runs.csv'}" in rep.stdout and len(list(csv.DictReader((out / "runs.csv").open()))) == 8
    assert {k: (out / "runs" / k / "eval.json").stat().st_mtime_ns for k in KEYS} == evals  # nothing replayed


def _doctor(run: Path, **values) -> None:
    """Set numbers of a run's cached outcome, as if its final policy had played them."""
    doc = json.loads((run / "eval.json").read_text())
    (run / "eval.json").write_text(json.dumps({**doc, **values}))


def test_the_comparisons_pair_runs_by_pattern_and_seed(reference, tmp_path):
    from zrob_imrl.outcome import EVAL_VERSION, double_stroke_run
    from zrob_imrl.stats import bootstrap_ci, mcnemar, sign_test
    from zrob_imrl.sweep_report import report

    out = tmp_path / "sweep"
    shutil.copytree(reference[0], out)
    shutil.rmtree(out / "runs" / "triplets" / "ext" / "seed-1")    # int/triplets/seed-1 has no pair now
    multi = {"straight_eighths/ext/seed-0": 0.0, "straight_eighths/ext/seed-1": 0.25, "triplets/ext/seed-0": 0.5,
             "straight_eighths/int/seed-0": 0.3, "straight_eighths/int/seed-1": 0.2, "triplets/int/seed-0": 0.9,
             "triplets/int/seed-1": 0.4}
    recall = {k: 0.8 if k == "straight_eighths/int/seed-1" else 0.95 for k in multi}
    for k in multi:
        _doctor(out / "runs" / k, multi=multi[k], recall=recall[k], multi_hits=multi[k] if "/int/" in k else 0.0,
                double_run=double_stroke_run(multi[k], recall[k]))
    stale = out / "runs" / "triplets" / "int" / "seed-1"
    _doctor(stale, version=EVAL_VERSION - 1)                           # made by an older evaluate: remade
    report(out)
    assert json.loads((stale / "eval.json").read_text())["version"] == EVAL_VERSION
    [c] = list(csv.DictReader((out / "comparisons.csv").open()))
    pairs = ["straight_eighths/{}/seed-0", "straight_eighths/{}/seed-1", "triplets/{}/seed-0"]
    a = [multi[p.format("int")] for p in pairs]
    b = [multi[p.format("ext")] for p in pairs]
    d = np.subtract(a, b)
    runs_a = [double_stroke_run(multi[p.format("int")], recall[p.format("int")]) for p in pairs]
    runs_b = [double_stroke_run(multi[p.format("ext")], recall[p.format("ext")]) for p in pairs]
    assert (c["setting"], c["baseline"], c["pairs"], c["double_runs"], c["baseline_double_runs"]) == (
        "int", "ext", "3", str(sum(runs_a)), str(sum(runs_b)))
    m = mcnemar(runs_a, runs_b)
    assert (int(c["only_setting"]), int(c["only_baseline"]), float(c["p_mcnemar"])) == (m.b, m.c, m.p) == (1, 1, 1.0)
    assert float(c["p_holm"]) == m.p                                    # one comparison: Holm changes nothing
    assert (int(c["sign_pos"]), int(c["sign_neg"])) == sign_test(d)[:2] == (2, 1)
    assert float(c["d_multi"]) == pytest.approx(0.65 / 3)
    assert (float(c["d_multi_lo"]), float(c["d_multi_hi"])) == pytest.approx(bootstrap_ci(d))
    assert float(c["d_multi_hits"]) == pytest.approx(np.mean(a)) and float(c["d_recall"]) == pytest.approx(-0.05)
    settings = {r["setting"]: r for r in csv.DictReader((out / "settings.csv").open())}
    assert (settings["ext"]["finished"], settings["int"]["finished"]) == ("3", "4")
    assert settings["ext"]["double_runs"] == "2" and float(settings["ext"]["multi_mean"]) == pytest.approx(0.25)
    md = (out / "results.md").read_text()
    assert "| int | ext | 3 | 2 | 2 | 1 / 1 | 1 | 1 | 2 / 1 |" in md and "+0.217 [" in md


def test_the_verdict_is_the_protocols_claim():
    """A setting reproduces the claim only with mean recall >= 0.9, more double-stroke runs than
    its baseline, and Holm-adjusted McNemar p < 0.05 (docs/experiments.md); the examples show
    the reproducing setting with the smallest p, else the setting with the intrinsic reward with the most double-stroke runs."""
    from zrob_imrl.sweep_report import _verdict_lines, chosen, verdict

    settings = [{"setting": "a", "recall_mean": 0.95, "intrinsic": True}, {"setting": "b", "recall_mean": 0.85, "intrinsic": True},
                {"setting": "c", "recall_mean": 0.9, "intrinsic": True}, {"setting": "d", "recall_mean": 0.99, "intrinsic": True},
                {"setting": "e", "recall_mean": 1.0, "intrinsic": False}]
    comps = [{"setting": "a", "baseline": "ext", "double_runs": 12, "only_setting": 11, "only_baseline": 1, "p_holm": 0.02},
             {"setting": "b", "baseline": "ext", "double_runs": 20, "only_setting": 20, "only_baseline": 0, "p_holm": 1e-5},
             {"setting": "c", "baseline": "ext", "double_runs": 9, "only_setting": 9, "only_baseline": 0, "p_holm": 0.049},
             {"setting": "d", "baseline": "ext", "double_runs": 1, "only_setting": 0, "only_baseline": 11, "p_holm": 0.002},
             {"setting": "e", "baseline": "ext", "double_runs": 30, "only_setting": 29, "only_baseline": 0, "p_holm": 1e-8}]
    v = {x["setting"]: x for x in verdict(settings, comps)}
    assert [s for s in "abcde" if v[s]["reproduces"]] == ["a", "c"]    # b: recall 0.85; d: fewer, not more
    assert not v["b"]["keeps_midi"] and not v["d"]["more_double_runs"]
    assert v["e"]["significant"] and not v["e"]["reproduces"]           # no intrinsic reward: not the claim
    assert chosen(list(v.values()), comps)["setting"] == "a"            # the smaller p of the two
    none = verdict(settings, [dict(c, p_holm=0.06) for c in comps])
    assert not any(x["reproduces"] for x in none)
    assert chosen(none, comps)["setting"] == "b"                        # the most double-stroke runs with r_int
    # the verdict in words names the extrinsic-only effect as such, never as the claim
    ci = {"d_multi": 0.2, "d_multi_lo": 0.1, "d_multi_hi": 0.3, "d_multi_hits": 0.2, "d_multi_hits_lo": 0.1,
          "d_multi_hits_hi": 0.3, "baseline_double_runs": 1, "pairs": 30}
    text = "\n".join(_verdict_lines(settings, [dict(c, **ci) for c in comps], list(v.values()), []))
    assert "**`a` reproduces the claim**" in text and "`e` reproduces" not in text
    assert "`e` has no intrinsic reward, yet passes the same test" in text


def test_a_block_in_docs_links_from_there_and_its_commands_run_from_the_root(reference, tmp_path):
    """docs/experiments.md holds a sweep's block too: its links are read from docs/, its
    commands are typed at the repository's root, as the README's are."""
    out = tmp_path / "results" / "sweep"
    shutil.copytree(reference[0], out)
    (tmp_path / "docs").mkdir()
    page = tmp_path / "docs" / "page.md"
    page.write_text("# x\n<!-- experiment:start -->\n<!-- experiment:end -->\n")
    rep = sweep("--report", "results/sweep", "--readme", "docs/page.md", cwd=tmp_path)
    assert rep.returncode == 0, rep.stderr
    text = page.read_text()
    assert "\nzrob sweep --report results/sweep --readme docs/page.md\n" in text
    assert "(`results/sweep`)" in text and "the protocol is [docs/experiments.md](experiments.md)" in text
    links = re.findall(r"\]\(([^)]+\.png)\)", text)
    assert links and all(l.startswith("../results/sweep/fig") and (page.parent / l).is_file() for l in links)


def test_the_readme_gets_the_verdict_the_table_and_the_figures(reference, tmp_path):
    out = tmp_path / "sweep"
    shutil.copytree(reference[0], out)
    readme = tmp_path / "README.md"
    readme.write_text("# x\n\nbefore\n<!-- experiment:start -->\nold\n<!-- experiment:end -->\nafter\n")
    rep = sweep("--report", out, "--readme", readme, cwd=tmp_path)     # from the repository's root
    assert rep.returncode == 0, rep.stderr
    text = readme.read_text()
    assert text.startswith("# x\n\nbefore\n<!-- experiment:start -->\n") and text.endswith("<!-- experiment:end -->\nafter\n")
    assert "old" not in text and "8 runs: 2 patterns x 2 settings x 2 seeds 0-1" in text and "mean over 1 take of" in text
    assert "No setting with the intrinsic reward reproduces the claim" in text   # 4 pairs: no McNemar p can be under 0.05
    assert "| `int` | `ext` | 4/4 |" in text and "| `ext` |  | 4/4 |" in text
    assert f"\nzrob sweep --report {os.path.relpath(out, tmp_path)} --readme README.md\n" in text
    for pattern in ("straight_eighths", "triplets"):
        for setting in ("int", "ext"):
            fig = out / f"fig14_{pattern}_{setting}.png"
            assert fig.stat().st_size > 0 and f"({os.path.relpath(fig, tmp_path)})" in text
    assert (out / "fig12_int-episodic_reward.png").stat().st_size > 0
    assert "## Verdict" in (out / "results.md").read_text()
    assert "[straight_eighths, seed 0](" in text
    # kept runs (no policy): the examples come from eval.json; a run that keeps neither its
    # takes nor its policy is not shown, and its pair gives way to the next seed
    for p in out.rglob("*.pt"):
        p.unlink()
    ev = out / "runs" / "straight_eighths" / "int" / "seed-0" / "eval.json"
    doc = json.loads(ev.read_text())
    assert len(doc.pop("examples")) == 1   # the grid's 1 take (at most outcome.EXAMPLE_TAKES)
    ev.write_text(json.dumps(doc))
    for fig in out.glob("fig14_*.png"):
        fig.unlink()
    rep = sweep("--report", out, "--readme", readme)
    assert rep.returncode == 0, rep.stderr
    text = readme.read_text()
    assert "[straight_eighths, seed 1](" in text and "[triplets, seed 0](" in text
    assert len(list(out.glob("fig14_*.png"))) == 4


def test_a_readme_without_the_block_is_refused_before_anything_runs(reference, tmp_path):
    out = tmp_path / "sweep"
    shutil.copytree(reference[0], out)
    (out / "runs.csv").unlink()
    readme = tmp_path / "README.md"
    readme.write_text("# no block here\n")
    rep = sweep("--report", out, "--readme", readme)
    assert rep.returncode == 2 and len(rep.stderr.strip().splitlines()) == 1
    assert "experiment:start" in rep.stderr and readme.read_text() == "# no block here\n"
    assert not (out / "runs.csv").exists()
    rep = sweep("--report", out, "--readme", tmp_path / "missing.md")
    assert rep.returncode == 2 and "missing.md" in rep.stderr


def test_readme_without_report_is_refused(tmp_path):
    rep = sweep(write_grid(tmp_path / "grid.yaml"), "--out", tmp_path / "sweep", "--readme", tmp_path / "README.md")
    assert rep.returncode == 2 and "--readme goes with --report" in rep.stderr
    assert len(rep.stderr.strip().splitlines()) == 1 and not (tmp_path / "sweep").exists()


def test_a_grid_names_the_baseline_of_a_setting():
    from zrob_imrl.sweep import SweepError, baselines, grid_from_dict

    grid = grid_from_dict({**GRID, "settings": {"ext": {}, "a": {"intrinsic": True},
                                                "b": {"intrinsic": True, "baseline": "a"}}}, ROOT)
    assert baselines([s.name for s in grid.settings], {s.name: s.baseline for s in grid.settings}) == {
        "a": "ext", "b": "a"}
    assert baselines(["x", "y"]) == {}                                  # no ext: nothing is compared
    with pytest.raises(SweepError, match="'b' names itself as its baseline"):
        grid_from_dict({**GRID, "settings": {"b": {"baseline": "b"}}}, ROOT)
    with pytest.raises(SweepError, match="baseline must be the name of another setting"):
        grid_from_dict({**GRID, "settings": {"b": {"baseline": 1}}}, ROOT)


def _interrupted(sweep_dir: Path) -> tuple[list[str], list[str]]:
    """(finished runs: trained and evaluated, runs past their first checkpoint but unfinished)."""
    done, midway = [], []
    for key in KEYS:
        i = info(sweep_dir / "runs" / key)
        if i and i.get("status") == "done" and (sweep_dir / "runs" / key / "eval.json").exists():
            done.append(key)
        elif i and i.get("episode", 0) >= 1:
            midway.append(key)
    return done, midway


def test_sigkill_of_the_driver_then_restart_matches_an_uninterrupted_sweep(reference, tmp_path):
    ref, _ = reference
    grid, out = write_grid(tmp_path / "grid.yaml"), tmp_path / "sweep"
    proc = subprocess.Popen([*ZROB, "sweep", str(grid), "--out", str(out), "--quiet"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True)
    def signal_session(sig: int) -> None:
        for pid in [proc.pid, *session_pids(proc.pid)]:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass

    try:
        deadline = time.time() + 300
        while time.time() < deadline:
            done, midway = _interrupted(out)
            if done and midway:
                # freeze the whole session, then look again: a run seen mid-way may have
                # finished between the look and the kill
                signal_session(signal.SIGSTOP)
                time.sleep(0.2)
                done, midway = _interrupted(out)
                if done and midway:
                    break
                signal_session(signal.SIGCONT)
            if proc.poll() is not None:
                pytest.fail(f"the sweep ended before it could be killed mid-way: {proc.stderr.read().decode()}")
            time.sleep(0.005)
        else:
            pytest.fail("the sweep made no progress")
    finally:
        kill_session(proc)
    done, midway = _interrupted(out)
    assert done and midway and len(done) < len(KEYS)
    kept = {k: files(out / "runs" / k) for k in done}
    again = sweep(grid, "--out", out, "--quiet")
    assert again.returncode == 0, again.stderr
    assert f"{len(done)} already finished, {len(KEYS) - len(done)} run now, 0 failed" in again.stdout
    assert {k: files(out / "runs" / k) for k in done} == kept        # finished runs untouched
    for key in KEYS:
        assert (out / "runs" / key / "metrics.jsonl").read_bytes() == (ref / "runs" / key / "metrics.jsonl").read_bytes(), key
        mine, theirs = (json.loads((d / "runs" / key / "eval.json").read_text()) for d in (out, ref))
        assert {k: v for k, v in mine.items() if k != "path"} == {k: v for k, v in theirs.items() if k != "path"}


def test_a_failed_run_is_reported_and_the_sweep_goes_on(tmp_path):
    grid = write_grid(tmp_path / "grid.yaml", patterns=[GRID["patterns"][1]], settings={"ext": {}},
                      episodes=1, steps=2)
    blocked = tmp_path / "sweep" / "runs" / "triplets" / "ext" / "seed-1"
    blocked.parent.mkdir(parents=True)
    blocked.write_text("a file where the run directory goes")
    res = sweep(grid, "--out", tmp_path / "sweep", "--quiet", "--max-concurrent", "1")
    assert res.returncode == 1
    assert "run triplets/ext/seed-1 failed: " in res.stderr and "Traceback" not in res.stderr
    assert "1 run(s) failed" in res.stderr.splitlines()[-1], res.stderr
    assert info(tmp_path / "sweep" / "runs" / "triplets" / "ext" / "seed-0")["status"] == "done"
    rows = list(csv.DictReader((tmp_path / "sweep" / "runs.csv").open()))
    assert [(r["seed"], r["status"]) for r in rows] == [("0", "done")]


# the wrapper fails the command if ray was imported: a bad grid must stop before Ray starts
NO_RAY = ("import sys; from zrob_imrl.cli import main; rc = main(sys.argv[1:]); "
          "sys.exit(rc if 'ray' not in sys.modules else 99)")


@pytest.mark.parametrize("changes, message", [
    ({"setings": GRID["settings"]}, "unknown key 'setings'; did you mean 'settings'?"),
    ({"settings": {"int": {"set": ["curiosity.betta=1"]}}}, "setting 'int': unknown config key 'curiosity.betta'; did you mean 'curiosity.beta'?"),
    ({"patterns": [GRID["patterns"][0], "nowhere/missing.mid"]}, "nowhere/missing.mid' not found"),
    ({"seeds": []}, "is an empty grid: no seeds"),
    ({"settings": {"ext": {}, "int": {"baseline": "exy"}}}, "baseline 'exy' is not a setting of the grid; did you mean 'ext'?"),
])
def test_a_bad_grid_starts_nothing(tmp_path, changes, message):
    grid = write_grid(tmp_path / "grid.yaml", **changes)
    res = subprocess.run([sys.executable, "-c", NO_RAY, "sweep", str(grid), "--out", str(tmp_path / "sweep")],
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and res.stderr.startswith("zrob sweep: error: ") and message in res.stderr
    assert res.stdout == "" and not (tmp_path / "sweep").exists()


def test_without_ray_one_line_says_how_to_install_it(tmp_path):
    code = "import sys; sys.modules['ray'] = None; " + NO_RAY.replace("'ray' not in sys.modules", "True")
    res = subprocess.run([sys.executable, "-c", code, "sweep", str(write_grid(tmp_path / "grid.yaml")),
                          "--out", str(tmp_path / "sweep")], capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr == 'zrob sweep: error: zrob sweep needs Ray: pip install -e ".[sweep]"\n'
    assert not (tmp_path / "sweep").exists()


def test_a_run_made_with_another_config_is_refused(reference, tmp_path):
    out, _ = reference
    res = sweep(write_grid(tmp_path / "grid.yaml", steps=4), "--out", out)
    assert res.returncode == 2
    assert "straight_eighths/ext/seed-0" in res.stderr and "train.steps=3" in res.stderr and "4" in res.stderr


def test_an_address_where_no_cluster_answers_starts_nothing(tmp_path):
    import socket

    with socket.socket() as s:  # a loopback port that is bound but does not listen: refused
        s.bind(("127.0.0.1", 0))
        address = f"127.0.0.1:{s.getsockname()[1]}"
        res = sweep(write_grid(tmp_path / "grid.yaml"), "--out", tmp_path / "sweep", "--address", address)
    assert res.returncode == 2
    assert res.stderr == f"zrob sweep: error: no Ray cluster answers at {address!r}: Connection refused\n"
    assert not (tmp_path / "sweep").exists()


def _protocol_settings() -> dict[str, list[str]]:
    """Name -> overrides of the settings table in docs/experiments.md."""
    table = {}
    for line in (ROOT / "docs" / "experiments.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and re.fullmatch(r"`[^`]+`", cells[0]):
            table[cells[0].strip("`")] = re.findall(r"`([^`]+)`", cells[1])
    return table


@pytest.mark.parametrize("name, seeds", [("intrinsic", range(10)), ("intrinsic-fresh", range(100, 110))])
def test_the_shipped_experiment_grids_are_the_protocols(name, seeds, tmp_path):
    from zrob_imrl.sweep import baselines, load_grid, plan

    grid = load_grid(ROOT / "configs" / "sweeps" / f"{name}.yaml")
    table = _protocol_settings()
    assert len(table) == 12 and grid.name == name and grid.seeds == list(seeds)
    assert {s.name: list(s.sets) for s in grid.settings} == table          # names and overrides as the table
    assert all(s.intrinsic == ("train.intrinsic=false" not in s.sets) for s in grid.settings)
    assert sorted(p.name for p in grid.patterns) == sorted(p.name for p in (ROOT / "midi").glob("*.mid"))
    assert (grid.episodes, grid.steps, grid.takes) == (200, 25, 10)
    assert set(grid.sets) == {"train.record=false", "onsets.model=shipped:1", "sim.jitter=0.002",
                              "sim.param_noise=0.02", "agent.warmup_steps=25", "agent.start_offset=0.9"}
    base = baselines([s.name for s in grid.settings], {s.name: s.baseline for s in grid.settings})
    assert base == {**{s: "ext" for s in table if s != "ext"}, "paper-progress": "paper-ext",
                    "merged-progress": "merged-ext"}
    specs = plan(grid, tmp_path / "sweep")     # every setting's overrides load as a config
    assert len(specs) == 5 * 12 * 10 and not (tmp_path / "sweep").exists()


def test_the_replication_grid_differs_from_the_experiments_only_as_registered(tmp_path):
    """docs/experiments.md, "Replication with the detector of 2026-12-24": three of the
    experiment's settings as they are, fresh seeds 200-209 and the detector shipped:3."""
    from zrob_imrl.sweep import baselines, load_grid, plan

    fresh = load_grid(ROOT / "configs" / "sweeps" / "intrinsic-fresh.yaml")
    rep = load_grid(ROOT / "configs" / "sweeps" / "intrinsic-replication.yaml")
    assert rep.name == "intrinsic-replication" and rep.seeds == list(range(200, 210))
    assert not set(rep.seeds) & set(fresh.seeds) and not set(rep.seeds) & set(range(10))
    same = {s.name: s for s in fresh.settings}
    assert [s.name for s in rep.settings] == ["ext", "surprise", "norm-1"]
    assert all((s.sets, s.intrinsic) == (same[s.name].sets, same[s.name].intrinsic) for s in rep.settings)
    assert set(rep.sets) ^ set(fresh.sets) == {"onsets.model=shipped:1", "onsets.model=shipped:3"}
    assert [p.name for p in rep.patterns] == [p.name for p in fresh.patterns]
    assert (rep.episodes, rep.steps, rep.takes) == (fresh.episodes, fresh.steps, fresh.takes)
    names = [s.name for s in rep.settings]
    assert baselines(names, {s.name: s.baseline for s in rep.settings}) == {"surprise": "ext", "norm-1": "ext"}
    assert len(plan(rep, tmp_path / "sweep")) == 150


def test_the_kept_replication_is_its_grids_150_runs_made_with_shipped_3():
    """results/intrinsic-replication (docs/experiments.md): every run of the grid finished,
    each made with the detector the replication is about."""
    from zrob_imrl.audio.onset_model import model_digest
    from zrob_imrl.sweep import load_grid, plan, run_state
    from zrob_imrl.train import Run

    specs = plan(load_grid(ROOT / "configs" / "sweeps" / "intrinsic-replication.yaml"),
                 ROOT / "results" / "intrinsic-replication")
    assert len(specs) == 150 and all(run_state(s.path) == "done" for s in specs)
    digests = {Run(s.path).info["onset_model"]["sha256"] for s in specs[::7]}
    assert digests == {model_digest("shipped:3")} and model_digest("shipped:3") != model_digest("shipped:1")


def test_the_kept_experiment_is_still_the_grids_under_the_newer_detector():
    """The 600 kept runs of results/intrinsic-fresh were made with the detector shipped then
    (their config says ``onsets.model: ""``, their run.json its SHA-256). The grid pins that
    model by name, and the runs read as made with it: the README's command to make the table
    again plans them as finished runs of this grid instead of refusing them."""
    from zrob_imrl.audio.onset_model import model_digest
    from zrob_imrl.sweep import load_grid, plan, run_state
    from zrob_imrl.train import Run

    out = ROOT / "results" / "intrinsic-fresh"
    specs = plan(load_grid(ROOT / "configs" / "sweeps" / "intrinsic-fresh.yaml"), out)
    assert len(specs) == 600 and all(run_state(s.path) == "done" for s in specs)
    run = Run(specs[0].path)
    assert run.info["onset_model"] == {"file": "", "sha256": model_digest("shipped:1")}
    assert run.cfg.onsets.model == "shipped:1" and model_digest("") != model_digest("shipped:1")


def test_runs_start_seed_by_seed_so_a_partial_sweep_holds_whole_pairs(tmp_path):
    from zrob_imrl.sweep import execution_order, grid_from_dict, plan

    grid = grid_from_dict({**GRID, "seeds": [5, 3]}, ROOT)
    specs = plan(grid, tmp_path / "sweep")
    order = [s.key for s in execution_order(specs)]
    assert sorted(order) == sorted(s.key for s in specs)            # every run, once
    # the first half is every (pattern, setting) on the grid's first seed, settings side by side
    assert order[:4] == ["straight_eighths/ext/seed-5", "straight_eighths/int/seed-5",
                         "triplets/ext/seed-5", "triplets/int/seed-5"]
    assert {k.rsplit("-", 1)[1] for k in order[4:]} == {"3"}


def test_the_seeds_of_a_pattern_and_setting_are_grouped_into_tasks(tmp_path):
    """At most group_seeds seeds a task, few enough that every CPU gets a task, in the runs' order."""
    from zrob_imrl.sweep import execution_order, grid_from_dict, plan, tasks

    grid = grid_from_dict({**GRID, "seeds": [5, 3, 8, 1]}, ROOT)
    todo = execution_order(plan(grid, tmp_path / "sweep"))              # 2 patterns x 2 settings x 4 seeds
    keys = lambda ts: [[s.key.replace("straight_eighths", "se") for s in t] for t in ts]  # noqa: E731
    assert keys(tasks(todo, capacity=2, group_seeds=10))[:2] == [
        [f"se/ext/seed-{n}" for n in (5, 3, 8, 1)], [f"se/int/seed-{n}" for n in (5, 3, 8, 1)]]
    assert len(tasks(todo, capacity=8, group_seeds=10)) == 8          # 16 runs, 8 CPUs: groups of 2
    two = keys(tasks(todo, capacity=8, group_seeds=3))
    assert two[:4] == [["se/ext/seed-5", "se/ext/seed-3"], ["se/int/seed-5", "se/int/seed-3"],
                       ["triplets/ext/seed-5", "triplets/ext/seed-3"], ["triplets/int/seed-5", "triplets/int/seed-3"]]
    assert [len(t) for t in tasks(todo, capacity=2, group_seeds=1)] == [1] * 16
    assert sorted(s.key for t in tasks(todo, 2, 3) for s in t) == sorted(s.key for s in todo)


def test_a_sweep_kept_without_its_large_files_is_finished_and_reports_the_same(reference, tmp_path):
    """What git keeps of a sweep under results/ (results/.gitignore): a restart finds every
    run finished, and the report's tables are the full sweep's."""
    from zrob_imrl.train import KEPT_FILES

    out, _ = reference
    assert subprocess.run([*ZROB, "sweep", "--report", str(out)], capture_output=True).returncode == 0
    probe = ROOT / "results" / "probe-sweep" / "runs" / KEYS[0]
    names = sorted(str(p.relative_to(out / "runs" / KEYS[0])) for p in (out / "runs" / KEYS[0]).rglob("*") if p.is_file())
    ignored = subprocess.run(["git", "-C", str(ROOT), "check-ignore", *[str(probe / n) for n in names]],
                             capture_output=True, text=True).stdout.split()
    assert sorted(n for n in names if str(probe / n) not in ignored) == sorted(KEPT_FILES)

    kept = tmp_path / "kept"
    shutil.copytree(out, kept)
    for key in KEYS:
        for p in (kept / "runs" / key).iterdir():
            if p.name not in KEPT_FILES:
                shutil.rmtree(p) if p.is_dir() else p.unlink()
    before = {k: files(kept / "runs" / k) for k in KEYS}
    again = sweep(write_grid(tmp_path / "grid.yaml"), "--out", kept, "--quiet")
    assert again.returncode == 0, again.stderr
    assert "8 already finished, 0 run now" in again.stdout
    assert {k: files(kept / "runs" / k) for k in KEYS} == before
    for name in ("runs.csv", "summary.csv", "comparisons.csv"):
        want = (out / name).read_text().replace(str(out), "")
        assert (kept / name).read_text().replace(str(kept), "") == want
    assert any(p.suffix == ".png" for p in kept.iterdir())  # the learning curves, from curves.json

    rep = subprocess.run([*ZROB, "sweep", "--report", str(kept), "--replay"], capture_output=True, text=True)
    assert rep.returncode == 2 and len(rep.stderr.strip().splitlines()) == 1
    assert "kept without its policy.pt" in rep.stderr


def test_start_region_splits_every_run_by_where_it_started(reference, capsys):
    """benchmarks/start_region.py (exploratory): every finished run is counted once, under
    the start it shares with the other settings of its seed, and the double-stroke runs it
    counts are the report's."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import start_region

    out = reference[0]
    assert start_region.main([str(out), "--takes", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("4 starts (pattern x seed), ")
    rows = {r["setting"]: r for r in csv.DictReader((out / "settings.csv").open())}
    for line in lines[2:4]:
        name, runs, d1, _, n1, d2, _, n2, *_ = line.split()
        assert int(runs) == int(n1) + int(n2) == 4
        assert int(d1) + int(d2) == int(rows[name]["double_runs"])
    assert start_region.main([str(out / "runs")]) == 2   # not a sweep directory: one line, status 2


def test_a_kept_run_gets_its_examples_back_only_by_an_identical_run(reference, tmp_path):
    """scripts/restore_examples.py trains a kept run again (no policy on disk) and writes the
    examples into its eval.json only when every number and curves.json come out the same."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
    import restore_examples

    run = tmp_path / "run"
    shutil.copytree(reference[0] / "runs" / KEYS[1], run)
    for p in run.rglob("*.pt"):
        p.unlink()
    doc = json.loads((run / "eval.json").read_text())
    examples = doc.pop("examples")
    (run / "eval.json").write_text(json.dumps(doc))
    assert restore_examples.main([str(run)]) == 0
    assert json.loads((run / "eval.json").read_text()) == {**doc, "examples": examples}
    # a kept run that its config no longer reproduces is left as it was
    doc["f1"] = doc["f1"] - 0.5
    (run / "eval.json").write_text(json.dumps(doc))
    assert restore_examples.restore(run).endswith("differs from the kept run in f1")
    assert "examples" not in json.loads((run / "eval.json").read_text())
    assert restore_examples.main([str(tmp_path / "nothing")]) == 2


def test_a_run_made_with_another_onset_model_is_not_kept_as_this_grids(reference, tmp_path):
    """Every run records its onset model's SHA-256; a sweep started again over a run made
    with another detector (the shipped model changed since) stops in one line, and a run
    made before the record existed is kept as it is."""
    out, _ = reference
    copy = tmp_path / "sweep"
    shutil.copytree(out, copy)
    run = copy / "runs" / KEYS[0]
    doc = info(run)
    assert len(doc["onset_model"]["sha256"]) == 64 and doc["onset_model"]["file"] == ""
    del doc["onset_model"]
    (run / "run.json").write_text(json.dumps(doc))             # a run from before the record: kept
    again = sweep(write_grid(tmp_path / "grid.yaml"), "--out", copy, "--quiet")
    assert again.returncode == 0, again.stderr
    doc["onset_model"] = {"file": "", "sha256": "0" * 64}
    (run / "run.json").write_text(json.dumps(doc))
    before = files(run)
    again = sweep(write_grid(tmp_path / "grid.yaml"), "--out", copy, "--quiet")
    assert again.returncode == 2 and again.stderr.strip().count("\n") == 0, again.stderr
    assert "another detector" in again.stderr and KEYS[0] in again.stderr
    assert files(run) == before
