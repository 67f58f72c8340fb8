"""``python -m addon COMMAND …``: hands the command line to the command it names.

Each command module owns its parser and its ``main``; this one only chooses among them.
"""

import argparse
import sys

from . import extract, extract_many
from .arguments import OneLineParser

COMMANDS = {"extract": extract, "extract-many": extract_many}
PROG = "python -m addon"


def build_parser():
    listed = "\n".join(f"  {name:<14}{command.HELP}" for name, command in COMMANDS.items())
    parser = OneLineParser(
        prog=PROG, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Median Cut Lights: turn a lat-long HDR light probe into directional (sun) lights.",
        epilog=f"commands:\n{listed}\n\n'{PROG} COMMAND --help' tells each command's options.")
    parser.add_argument("command", choices=COMMANDS, metavar="COMMAND", help=", ".join(COMMANDS))
    return parser


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] not in COMMANDS:
        build_parser().parse_args(argv[:1])  # --help, or one line on what is missing or unknown
    return COMMANDS[argv[0]].main(argv[1:], prog=f"{PROG} {argv[0]}")
