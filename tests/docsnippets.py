"""The code blocks of the README and docs/, read with a real Markdown parser (markdown-it-py).

Every code block is fenced with a language; what the language says decides how the test
suite treats it (`tests/test_docs.py`, and `docs/design.md`, "Snippets in the docs"):

``python``      run as written, in a fresh interpreter, from a copy of the repository
``bash``        run as written with ``bash -euo pipefail``, from such a copy
``console``     ``$ command`` lines run as written; what follows each is its exact output
``yaml``        a config overlay: must load with ``zrob_imrl.load_config``
``bash rig``    needs the robots or the AVR toolchain: every ``zrob`` line is parsed by the
                real command-line parser, its ``--config`` loaded and the files it names
                checked; every ``make`` line is dry-run (``make -n``)
anything else   (``text``, ``cpp``, ...) prose in monospace, not run

Indented code blocks and fences without a language are refused, so that no snippet
escapes the test by its spelling.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from markdown_it import MarkdownIt

ROOT = Path(__file__).resolve().parent.parent
RUN = {"python", "bash", "console"}


@dataclass(frozen=True)
class Snippet:
    path: Path          # the Markdown file
    line: int           # 1-based line of the opening fence
    info: str           # the fence's info string, e.g. "python" or "bash rig"
    code: str
    heading: str        # the nearest heading above it

    @property
    def id(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}:{self.info or 'untagged'}"


def doc_files() -> list[Path]:
    """The README and every Markdown file under docs/."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def snippets(path: Path) -> list[Snippet]:
    """Every code block of ``path`` in order, fenced or indented (an indented one has info '')."""
    out, heading = [], ""
    tokens = MarkdownIt("commonmark").parse(path.read_text())
    for i, t in enumerate(tokens):
        if t.type == "heading_open":
            heading = tokens[i + 1].content
        elif t.type in ("fence", "code_block"):
            info = " ".join(t.info.split()) if t.type == "fence" else "<indented>"
            out.append(Snippet(path, t.map[0] + 1, info, t.content, heading))
    return out


def all_snippets() -> list[Snippet]:
    return [s for p in doc_files() for s in snippets(p)]
