"""The command line: argparse front, subcommand registry and the commands; nothing imports it."""
