"""Command-line front end: a thin argparse layer over the library.

Exit codes: 0 ok, 2 bad input, 3 infeasible or not certified, 1 internal error.
Every expected error becomes one line on stderr, without a traceback.
"""

import argparse
import logging
import sys
from collections.abc import Callable, Sequence

from . import __version__
from .errors import LpvgenError

log = logging.getLogger("lpvgen")

#: Registered subcommands: name -> (help, add_arguments, run).
_COMMANDS: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None],
                           Callable[[argparse.Namespace], int]]] = {}


def command(name: str, help_text: str, add_arguments: Callable[[argparse.ArgumentParser], None]):
    """Register ``run(args) -> int`` as the subcommand ``name``."""
    def register(run: Callable[[argparse.Namespace], int]):
        _COMMANDS[name] = (help_text, add_arguments, run)
        return run
    return register


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``lpvgen`` with every registered subcommand."""
    from . import commands, commands_analysis, commands_cosim  # noqa: F401  (register the subcommands)

    parser = argparse.ArgumentParser(
        prog="lpvgen",
        description="Design sampling-period-dependent LPV H∞ controllers and emit them as C99.",
    )
    parser.add_argument("--version", action="version", version=f"lpvgen {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="show progress and solver details")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (help_text, add_arguments, _) in _COMMANDS.items():
        subparser = sub.add_parser(name, help=help_text, description=help_text)
        subparser.add_argument("--version", action="version", version=f"lpvgen {__version__}")
        add_arguments(subparser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI and return its exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="lpvgen: %(message)s", stream=sys.stderr)
    if args.command is None:
        parser.print_help()
        return 0
    _, _, run = _COMMANDS[args.command]
    try:
        return run(args)
    except LpvgenError as error:
        print(f"lpvgen {args.command}: error: {error}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt:
        print("lpvgen: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover - run through the package so commands register once
    from lpvgen.cli import main as package_main

    sys.exit(package_main())
