"""Every snippet of the README and docs/ runs as written (see tests/docsnippets.py for the rules).

A snippet that drifts from the code fails here: a renamed function, a changed option,
an output that reads differently.  Runnable snippets run in a scratch copy of the
repository's data (midi/, configs/), so that what they write (runs/, WAVs, plots) lands
there and not in the checkout.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import require_system
from docsnippets import ROOT, RUN, Snippet, all_snippets

SNIPPETS = all_snippets()
QUICKSTART = next(s for s in SNIPPETS if s.path.name == "README.md" and s.heading == "Quickstart")


def _by(kinds: set[str]) -> list:
    return [pytest.param(s, id=s.id) for s in SNIPPETS if s.info in kinds and s is not QUICKSTART]


@pytest.fixture(scope="module")
def workdirs(tmp_path_factory):
    """A scratch directory per page, holding what its snippets read by relative path;
    the snippets of one page share it (a later block may use what an earlier one made)."""
    made: dict[Path, Path] = {}

    def get(page: Path) -> Path:
        if page not in made:
            d = tmp_path_factory.mktemp(page.stem)
            for sub in ("midi", "configs"):
                shutil.copytree(ROOT / sub, d / sub)
            made[page] = d
        return made[page]

    return get


def _env() -> dict:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"  # this venv's zrob
    env["MPLBACKEND"] = "Agg"
    return env


def _run(cmd: list[str], cwd: Path, stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=cwd, input=stdin, env=_env(), capture_output=True, text=True, timeout=900)


def _fail_text(s: Snippet, p: subprocess.CompletedProcess) -> str:
    return f"{s.id} failed (exit {p.returncode}):\n{s.code}\n--- stdout\n{p.stdout[-3000:]}\n--- stderr\n{p.stderr[-3000:]}"


# --------------------------------------------------------------------- the rules


def test_every_code_block_is_fenced_with_a_language():
    bad = [s.id for s in SNIPPETS if s.info in ("", "<indented>")]
    assert not bad, ("give these code blocks a fenced language (python, bash, console, yaml, "
                     f"'bash rig', or text for prose): {bad}")


def test_the_docs_have_runnable_snippets():
    kinds = {s.info for s in SNIPPETS}
    assert {"python", "console", "bash rig", "yaml"} <= kinds


def test_quickstart_is_two_commands_that_ci_runs():
    lines = [l for l in QUICKSTART.code.splitlines() if l.strip() and not l.lstrip().startswith("#")]
    assert QUICKSTART.info == "bash" and len(lines) == 2
    assert "zrob train --midi midi/" in lines[0] and "pytest" in lines[1]
    ci = (ROOT / ".ci" / "run").read_text()
    assert "Quickstart" in ci and "${lines[0]}" in ci and "${lines[1]}" in ci  # .ci/run runs both


# ------------------------------------------------------------------ runnable ones


@pytest.mark.parametrize("snippet", _by(RUN))
def test_snippet_runs_as_written(snippet: Snippet, workdirs):
    """python and bash blocks run; console blocks print what they show.  One test in
    document order, so that a block may use what an earlier block of its page made."""
    workdir = workdirs(snippet.path)
    if snippet.info == "console":
        _console(snippet, workdir)
        return
    cmd = [sys.executable, "-"] if snippet.info == "python" else ["bash", "-euo", "pipefail", "-c", snippet.code]
    p = _run(cmd, workdir, stdin=snippet.code if snippet.info == "python" else None)
    assert p.returncode == 0, _fail_text(snippet, p)


def console_steps(code: str) -> list[tuple[str, list[str]]]:
    """``$ command`` lines with the output lines that follow each."""
    steps: list[tuple[str, list[str]]] = []
    for line in code.splitlines():
        if line.startswith("$ "):
            steps.append((line[2:], []))
        elif steps:
            steps[-1][1].append(line.rstrip())
        elif line.strip():
            raise AssertionError(f"a console block starts with '$ command', got {line!r}")
    return steps


def _matches(expected: list[str], got: list[str]) -> bool:
    """Exact lines; a line '...' stands for any number of lines."""
    pattern = "\n".join(".*?" if e == "..." else re.escape(e) for e in expected)
    return re.fullmatch(pattern, "\n".join(got), re.S) is not None


def _console(snippet: Snippet, workdir: Path) -> None:
    steps = console_steps(snippet.code)
    assert steps
    for cmd, expected in steps:
        p = _run(["bash", "-c", cmd + " 2>&1"], workdir)
        got = [l.rstrip() for l in p.stdout.rstrip("\n").splitlines()]
        while expected and not expected[-1]:
            expected = expected[:-1]
        assert _matches(expected, got), f"{snippet.id}: $ {cmd}\nexpected:\n" + "\n".join(expected) + \
            "\ngot:\n" + "\n".join(got)


# ------------------------------------------------------------ checked, not run


@pytest.mark.parametrize("snippet", _by({"yaml"}))
def test_yaml_snippet_is_a_valid_config(snippet: Snippet, tmp_path: Path):
    from zrob_imrl.config import load_config

    f = tmp_path / "snippet.yaml"
    f.write_text(snippet.code)
    load_config(f)


def _check_zrob_line(words: list[str], where: str) -> None:
    from zrob_imrl.cli import build_parser
    from zrob_imrl.config import load_config

    try:
        ns = build_parser().parse_args(words)
    except SystemExit:
        raise AssertionError(f"{where}: 'zrob {shlex.join(words)}' does not parse") from None
    if getattr(ns, "config", None):
        load_config(ROOT / ns.config, ns.overrides)
    for key in ("midi", "run"):
        value = getattr(ns, key, None)
        if key == "midi" and value:
            assert (ROOT / value).is_file(), f"{where}: {value} does not exist"


def _check_make_line(args: list[str], where: str) -> None:
    """Every target the line names is a rule of its Makefile (read from make's database,
    which needs none of the toolchain: a dry run would need the Arduino core's files)."""
    directory, targets, it = ROOT, [], iter(args)
    for a in it:
        if a == "-C":
            directory = ROOT / next(it)
        elif "=" not in a and not a.startswith("-"):
            targets.append(a)
    db = subprocess.run(["make", "-pRrq", "-C", str(directory), ":"], capture_output=True, text=True).stdout
    rules = {line.split(":", 1)[0] for line in db.splitlines() if ":" in line and not line.startswith(("#", "\t"))}
    missing = [t for t in targets if t not in rules]
    assert not missing, f"{where}: {directory.relative_to(ROOT)}/Makefile has no target {missing}"


@pytest.mark.parametrize("snippet", _by({"bash rig"}))
def test_rig_snippet_parses_and_its_files_exist(snippet: Snippet):
    for n, line in enumerate(snippet.code.splitlines()):
        words = shlex.split(line, comments=True)
        if not words:
            continue
        where = f"{snippet.id} line {n + 1}"
        if words[0] == "zrob":
            _check_zrob_line(words[1:], where)
        elif words[0] == "make":
            if shutil.which("make") is None:
                require_system("make")
            _check_make_line(words[1:], where)
        elif words[:2] == ["sudo", "apt-get"] or words[0] == "apt-get":
            continue  # installs system packages: not done from a test
        else:
            raise AssertionError(f"{where}: a 'bash rig' block holds zrob, make and apt-get lines only")


def test_readme_command_synopsis_matches_the_parser():
    """The option list under 'The command line' names only options the commands have."""
    from zrob_imrl.cli import build_parser

    block = next(s for s in SNIPPETS if s.path.name == "README.md" and s.heading == "The command line")
    sub = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    command = None
    seen = set()
    for line in block.code.splitlines():
        m = re.match(r"\s*zrob (\w+)", line)
        if m:
            command = m.group(1)
            assert command in sub, f"README lists 'zrob {command}', which does not exist"
            seen.add(command)
        if command is None:
            continue
        options = {o for a in sub[command]._actions for o in a.option_strings}
        usage = re.split(r"\s{2,}", line.strip())[0]  # the description follows two or more spaces
        for opt in re.findall(r"(?<![\w-])(--[a-z][a-z-]*)", usage):
            assert opt in options, f"README: 'zrob {command}' has no option {opt}"
    assert seen == set(sub), f"README's command list misses {sorted(set(sub) - seen)}"
