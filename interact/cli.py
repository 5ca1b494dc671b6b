"""The ``interact`` command: one parser, subcommands registered from ``interact.commands``.

Each subcommand module exposes ``register(subparsers)`` and sets ``func`` on its parser.
User errors (:class:`common.errors.UserError`) become one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from common.errors import UserError
from interact import __version__

# Subcommand modules, in the order ``interact --help`` lists them.
COMMAND_MODULES = (
    "interact.commands.simulate",
    "interact.commands.demo",
    "interact.commands.keyframes",
    "interact.commands.pose",
    "interact.commands.devices",
    "interact.commands.emulate",
    "interact.commands.render",
    "interact.commands.run",
    "interact.commands.replay",
    "interact.commands.export",
    "interact.commands.plot",
    "interact.commands.experiment",
    "interact.commands.bench",
)


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors as one line (no usage dump) and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="interact",
        description="A testbed for physical interaction with keyframe-animated characters.",
    )
    parser.add_argument("--version", action="version", version=f"interact {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    _plain_help(parser)
    return parser


def _plain(text: str | None) -> str | None:
    """Help as a terminal shows it: the docstrings' reST literals (double backticks) bare."""
    return None if text is None else text.replace("``", "")


def _plain_help(parser: argparse.ArgumentParser) -> None:
    """Every parser below ``parser``: help texts plain, and a description (its one-line help
    when the command gave none), so ``interact X Y --help`` always says what Y does."""
    parser.description = _plain(parser.description)
    for action in parser._actions:
        action.help = _plain(action.help)
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, child in action.choices.items():
                if not child.description:
                    child.description = helps.get(name)
                _plain_help(child)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"interact: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0
