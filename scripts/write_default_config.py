#!/usr/bin/env python3
"""Write configs/default.yaml from the config dataclasses, with each field's doc and unit.

    python scripts/write_default_config.py

The dataclass defaults in src/zrob_imrl/config.py are the source; tests check that the
shipped file still equals them.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import yaml

from zrob_imrl.config import Config

ROOT = Path(__file__).resolve().parent.parent
HEADER = """\
# zrob-imrl default config: the simulated pair of ZRob arms and the paper's defaults
# (N = 200 episodes of T = 25 steps, Table 2 hyperparameters, section 4.1 networks).
# Units are SI (s, Hz, rad, N*m).  Angles may be written as 'pi/8'.
# A file given with --config needs only the keys it changes; --set key=value goes on top.
# Arms: entries that name existing arms change them and keep the others; naming a new
# arm replaces the whole list.
# Written by scripts/write_default_config.py from src/zrob_imrl/config.py.
"""


def _scalar(value) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, width=10**6).strip()
    return text[:-4].rstrip() if text.endswith("\n...") or text.endswith(" ...") else text


def _comment(f: dataclasses.Field) -> str:
    doc, unit = f.metadata.get("doc", ""), f.metadata.get("unit", "")
    bits = [b for b in (doc, f"[{unit}]" if unit else "") if b]
    return f"  # {' '.join(bits)}" if bits else ""


def _emit(obj, indent: int, lines: list[str], first_prefix: str | None = None) -> None:
    pad = " " * indent
    for i, f in enumerate(dataclasses.fields(obj)):
        value = getattr(obj, f.name)
        prefix = first_prefix if (first_prefix is not None and i == 0) else pad
        if dataclasses.is_dataclass(value):
            doc = (type(value).__doc__ or "").strip().splitlines()[0]
            lines.append(f"{prefix}{f.name}:  # {doc}")
            _emit(value, indent + 2, lines)
        elif isinstance(value, list) and value and dataclasses.is_dataclass(value[0]):
            doc = (type(value[0]).__doc__ or "").strip().splitlines()[0]
            lines.append(f"{prefix}{f.name}:  # {doc}")
            for item in value:
                _emit(item, indent + 4, lines, first_prefix=pad + "  - ")
        else:
            lines.append(f"{prefix}{f.name}: {_scalar(value)}{_comment(f)}")
        if indent == 0 and (dataclasses.is_dataclass(value) or isinstance(value, list)):
            lines.append("")


def render() -> str:
    lines: list[str] = [HEADER]
    _emit(Config(), 0, lines)
    return "\n".join(lines).rstrip() + "\n"


def main() -> int:
    out = ROOT / "configs" / "default.yaml"
    out.write_text(render())
    print("wrote", out.relative_to(ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
