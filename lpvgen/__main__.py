"""``python -m lpvgen``: the CLI."""

from lpvgen.cli.main import run

run()
