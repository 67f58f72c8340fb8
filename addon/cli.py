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
    parser.add_argument("arguments", nargs=argparse.REMAINDER, metavar="…", help="the command's own arguments")
    return parser


def main(argv=None):
    arguments = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    return COMMANDS[arguments.command].main(arguments.arguments, prog=f"{PROG} {arguments.command}")
