"""The ``reconfig`` command line: one subcommand per module in ``reconfig.commands``.

Each command module defines ``register(subparsers)``, which adds its parser and sets
``run=function(args) -> exit code``. Bad input (``FormatError``, ``InputError``) is reported
as one line naming the file or field, with exit status 2; never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from reconfig.task import FormatError

#: Command modules under ``reconfig.commands``, in the order ``--help`` lists them.
COMMAND_MODULES = ("task", "suite", "check", "plan", "experts", "render", "handle", "train", "eval", "validate")


class InputError(ValueError):
    """A bad command-line argument or input file; the message says which."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="reconfig",
        description="Plan and execute the self-reconfiguration of a modular spacecraft.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(f"reconfig.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except (FormatError, InputError) as err:
        print(f"reconfig {args.command}: error: {err}", file=sys.stderr)
        return 2
    except FileNotFoundError as err:
        print(f"reconfig {args.command}: error: {err.filename}: no such file", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"reconfig {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
