"""Command-line front end: a thin argparse layer over the library.

Exit codes: 0 ok, 2 bad input, 3 infeasible or not certified, 1 internal error, 130 SIGINT,
143 SIGTERM. Every error becomes one line ``lpvgen <cmd>: error: ...`` on stderr, without a
traceback (``-v`` adds the traceback of an internal error).
"""

import argparse
import logging
import os
import sys
import warnings
from collections.abc import Sequence
from typing import NoReturn

# Every matrix of a design is small (< 200 × 200): OpenBLAS threads only cost time, and on a busy
# machine a descheduled thread stalls each call (docs/benchmarks.md). Set before numpy loads; the
# user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from lpvgen.cli import std_streams
from lpvgen.cli.registry import COMMANDS
from lpvgen.runtime import interrupts, mpl_config
from lpvgen.runtime.errors import LpvgenError
from lpvgen.runtime.version import __version__

log = logging.getLogger("lpvgen")


class UsageError(Exception):
    """A command line argparse refuses; ``prog`` is ``lpvgen`` or ``lpvgen <cmd>``."""

    def __init__(self, prog: str, message: str):
        super().__init__(message)
        self.prog = prog


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (the usage stays on ``--help``)."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(self.prog, message)


def _add_verbose(parser: argparse.ArgumentParser, default: object) -> None:
    parser.add_argument("-v", "--verbose", action="store_true", default=default,
                        help="show progress, solver details and the traceback of an internal error")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``lpvgen`` with every registered subcommand."""
    from lpvgen.cli import commands, commands_analysis, commands_cosim  # noqa: F401  (they register)

    parser = _Parser(
        prog="lpvgen",
        description="Design sampling-period-dependent LPV H∞ controllers and emit them as C99.",
    )
    parser.add_argument("--version", action="version", version=f"lpvgen {__version__}")
    _add_verbose(parser, False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, cmd in COMMANDS.items():
        subparser = sub.add_parser(name, help=cmd.help, description=cmd.help)
        subparser.add_argument("--version", action="version", version=f"lpvgen {__version__}")
        _add_verbose(subparser, argparse.SUPPRESS)  # after the subcommand too, without overriding
        cmd.add_arguments(subparser)
    return parser


def _usage_line(error: UsageError) -> str:
    message = str(error)
    if message.startswith("argument COMMAND: invalid choice"):
        word = message.split("'")[1] if "'" in message else "?"
        message = f"unknown command {word!r}; use one of {', '.join(COMMANDS)}"
    elif message.startswith("argument COMMAND"):
        message = f"{message}; use one of {', '.join(COMMANDS)}"
    return f"{error.prog}: error: {message}; see `{error.prog} --help`"


def _configure_logging(command: str, verbose: bool) -> list[logging.Handler]:
    """Warnings (and with -v everything) on stderr; progress lines on a terminal or with -v."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"lpvgen {command}: %(message)s"))
    root = logging.getLogger("lpvgen")
    root.addHandler(handler)
    root.setLevel(logging.DEBUG if verbose else logging.WARNING)
    progress = logging.getLogger("lpvgen.runtime.progress")
    show_progress = verbose or sys.stderr.isatty()
    progress.setLevel(logging.INFO if show_progress else logging.WARNING)
    # Numerical RuntimeWarnings (every result is checked afterwards) stay off stderr unless -v.
    logging.captureWarnings(True)
    logging.getLogger("py.warnings").setLevel(logging.DEBUG if verbose else logging.ERROR)
    logging.getLogger("py.warnings").addHandler(handler)
    return [handler]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI and return its exit code."""
    try:
        with std_streams.guarded_streams():
            return _main(argv)
    except std_streams.StdoutError as error:
        print(f"lpvgen: error: {error}", file=sys.stderr)
        return error.exit_code


def run() -> None:
    """The ``lpvgen`` command: :func:`main`, then the end of the process with its exit code.

    After SIGINT or SIGTERM (exit 130 or 143, the line already printed) the process ends at once
    (``os._exit``): the interpreter's own shutdown would join the threads of an interrupted process
    pool (``lpvgen report``'s runs), and a join interrupted there printed a traceback.
    """
    code = main()
    if code in interrupts.HANDLED.values():
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # a closed or broken stream: nothing more to say
                pass
        os._exit(code)
    sys.exit(code)


def _main(argv: Sequence[str] | None) -> int:
    mpl_config.ensure_config_dir()
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:
            prog = f"lpvgen {args.command}" if args.command else "lpvgen"
            raise UsageError(prog, f"unrecognized arguments: {' '.join(extra)}")
    except UsageError as error:
        print(_usage_line(error), file=sys.stderr)
        return 2
    if args.command is None:
        parser.print_help()
        return 0
    command = args.command
    names = ("lpvgen", "lpvgen.runtime.progress", "py.warnings")
    levels = {name: logging.getLogger(name).level for name in names}
    handlers = _configure_logging(command, args.verbose)
    restore_signals = interrupts.install()
    try:
        with warnings.catch_warnings():
            code = COMMANDS[command].run(args)
        sys.stdout.flush()  # a full or broken stdout shows here, as this command's error
        return code
    except std_streams.StdoutError as error:
        print(f"lpvgen {command}: error: {error}", file=sys.stderr)
        std_streams.silence_stdout()
        return error.exit_code
    except LpvgenError as error:
        print(f"lpvgen {command}: error: {error}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt as interrupt:
        code = interrupt.exit_code if isinstance(interrupt, interrupts.Interrupted) else 130
        name = "SIGTERM" if code == 143 else "SIGINT"
        print(f"lpvgen {command}: interrupted ({name}); nothing written", file=sys.stderr)
        return code
    except MemoryError:
        print(f"lpvgen {command}: error: out of memory; lower synthesis.max_memory so that lpvgen refuses "
              "such a problem before it starts, or reduce the problem (see docs/spec.md)", file=sys.stderr)
        return 3
    except RecursionError:
        print(f"lpvgen {command}: error: input nested too deep; check the input file", file=sys.stderr)
        return 2
    except Exception as error:  # noqa: BLE001 - one line, not a traceback (with -v: the traceback too)
        if args.verbose:
            log.exception("internal error")
        text = str(error).splitlines()[0][:200] if str(error) else ""
        print(f"lpvgen {command}: internal error: {type(error).__name__}: {text}; please report it "
              "(run with -v for the traceback)", file=sys.stderr)
        return 1
    finally:
        restore_signals()
        logging.captureWarnings(False)
        for name, level in levels.items():
            logging.getLogger(name).setLevel(level)
            for handler in handlers:
                logging.getLogger(name).removeHandler(handler)


if __name__ == "__main__":  # pragma: no cover - run through the package so commands register once
    from lpvgen.cli.main import main as package_main

    sys.exit(package_main())
