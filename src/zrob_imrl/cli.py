"""The ``zrob`` command: thin, it parses, loads the config, calls the library, prints.

Every command takes ``--config FILE`` and repeated ``--set dotted.key=value``.  Errors a
user can cause print one line on stderr and exit with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Callable, Sequence

from . import __version__
from .config import Config, load_config
from .errors import NotAvailableError, ZRobError


class _Parser(argparse.ArgumentParser):
    """argparse that exits with status 2 and one line, as the package's errors do."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _common() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(add_help=False)
    g = p.add_argument_group("config")
    g.add_argument("--config", metavar="FILE", help="YAML config over the defaults")
    g.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="overrides",
                   help="override one config value, e.g. --set train.episodes=20 (repeatable)")
    return p


def _cfg(args: argparse.Namespace) -> Config:
    return load_config(args.config, args.overrides)


def _print_json(doc: object) -> None:
    sys.stdout.write(json.dumps(doc) + "\n")


# ---------------------------------------------------------------------------- commands


def cmd_midi(args: argparse.Namespace) -> int:
    """Show how a MIDI file will be played."""
    from .score import load_midi

    pattern = load_midi(args.file, _cfg(args))
    if args.json:
        _print_json(pattern.to_dict())
        return 0
    print(f"{args.file}: {pattern.duration:.3f} s, {len(pattern.notes)} notes")
    print(f"{'time (s)':>9}  {'vel':>3}  {'note':>4}  arm")
    for n in pattern.notes:
        print(f"{n.time:9.4f}  {n.velocity:3d}  {n.pitch:4d}  {n.arm}")
    return 0


def cmd_config(args: argparse.Namespace) -> int:
    """Print the resolved config as YAML."""
    import yaml

    from .config import to_dict

    sys.stdout.write(yaml.safe_dump(to_dict(_cfg(args)), sort_keys=False))
    return 0


def _not_yet(issue: str) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        _cfg(args)  # still validate what the user gave
        raise NotAvailableError(f"'zrob {args.command}' is not available in this version yet ({issue})")
    return run


# ------------------------------------------------------------------------------ parser


def build_parser() -> argparse.ArgumentParser:
    common = _common()
    parser = _Parser(prog="zrob", description=(
        "Train ZRob drumming robots with intrinsically motivated reinforcement learning. "
        "Runs on the built-in simulated pair unless the config names hardware."))
    parser.add_argument("--version", action="version", version=f"zrob-imrl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("train", parents=[common], help="train the arms on a MIDI pattern (Algorithm 1)")
    p.add_argument("--midi", metavar="FILE")
    p.add_argument("--intrinsic", action="store_true", help="add the intrinsic reward")
    p.add_argument("--resume", metavar="RUN")
    p.set_defaults(func=_not_yet("the trainer is issue #6"))

    p = sub.add_parser("play", parents=[common], help="perform a learned action again and report")
    p.add_argument("--run", metavar="RUN")
    p.set_defaults(func=_not_yet("the trainer is issue #6"))

    p = sub.add_parser("midi", parents=[common], help="show how a MIDI file will be played")
    p.add_argument("file", metavar="FILE")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=cmd_midi)

    p = sub.add_parser("sim", parents=[common], help="play a pattern on the simulated arms")
    p.add_argument("--midi", metavar="FILE", required=True)
    p.set_defaults(func=_not_yet("the simulator is issue #3"))

    p = sub.add_parser("onsets", parents=[common], help="detect onsets in a recording")
    p.add_argument("audio", metavar="AUDIO")
    p.set_defaults(func=_not_yet("onset detection is issue #4"))

    p = sub.add_parser("devices", parents=[common], help="list audio inputs, serial ports, CAN interfaces")
    p.set_defaults(func=_not_yet("device listing is issue #4"))

    p = sub.add_parser("config", parents=[common], help="print the resolved config")
    p.set_defaults(func=cmd_config)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ZRobError as exc:
        msg = str(exc).replace("\n", " ")
        sys.stderr.write(f"zrob {args.command}: error: {msg}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"zrob {args.command}: interrupted\n")
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
