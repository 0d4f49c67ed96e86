"""The registry of CLI subcommands: command modules register into it, :mod:`lpvgen.cli.main` reads it.

It is separate from :mod:`lpvgen.cli.main` so that the command modules do not import the module that
imports them (the registry was an import cycle).
"""

import argparse
from collections.abc import Callable
from dataclasses import dataclass

AddArguments = Callable[[argparse.ArgumentParser], None]
Run = Callable[[argparse.Namespace], int]


@dataclass(frozen=True)
class Command:
    """One subcommand: its name, one-line help, argument declarations and ``run(args) -> exit code``."""

    name: str
    help: str
    add_arguments: AddArguments
    run: Run


#: Registered subcommands by name, in registration order.
COMMANDS: dict[str, Command] = {}


def command(name: str, help_text: str, add_arguments: AddArguments) -> Callable[[Run], Run]:
    """Register ``run(args) -> int`` as the subcommand ``name``.

    Parameters
    ----------
    name : str
        The subcommand as typed (``design``, ``emit``, ...).
    help_text : str
        One line for ``lpvgen --help``.
    add_arguments : callable
        Declares the subcommand's arguments on its parser.

    Returns
    -------
    callable
        A decorator that registers and returns ``run`` unchanged.
    """
    def register(run: Run) -> Run:
        COMMANDS[name] = Command(name, help_text, add_arguments, run)
        return run
    return register
