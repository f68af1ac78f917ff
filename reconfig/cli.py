"""The ``reconfig`` command line: one subcommand per module in ``reconfig.commands``.

Each command module defines ``register(subparsers)``, which adds its parser and sets
``run=function(args) -> exit code``. Bad input (``FormatError``, ``InputError``, an unreadable
path) is reported as one line naming the file or field, with exit status 2; never a traceback.
An output path that names one of the command's inputs is refused before anything runs. A
closed output pipe (``reconfig task show T | head``) ends the command quietly.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from reconfig.commands.errors import InputError
from reconfig.core.io import FormatError, same_file
from reconfig.view import gl

gl.set_default()  # before any command module imports mujoco

#: Command modules under ``reconfig.commands``, in the order ``--help`` lists them.
COMMAND_MODULES = ("task", "suite", "check", "plan", "experts", "render", "handle", "train", "eval", "validate")
#: Argument names that hold files a command writes, and files or folders it reads.
OUTPUT_ARGS = ("out", "json")
INPUT_ARGS = ("task", "plan", "input", "suite", "motion", "config", "checkpoint")
#: Exit status after a closed output pipe, as for a process killed by SIGPIPE.
BROKEN_PIPE_STATUS = 141


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="reconfig",
        description="Plan and execute the self-reconfiguration of a modular spacecraft.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(f"reconfig.commands.{name}").register(sub)
    return parser


def check_outputs_are_not_inputs(args) -> None:
    """InputError when an output argument names the same file as an input argument."""
    for out_name in OUTPUT_ARGS:
        out = getattr(args, out_name, None)
        if not isinstance(out, str):
            continue
        for in_name in INPUT_ARGS:
            src = getattr(args, in_name, None)
            if isinstance(src, str) and (same_file(out, src) or os.path.abspath(out) == os.path.abspath(src)):
                raise InputError(f"--{out_name} {out}: is the input {src}; refusing to overwrite it")


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's last flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        check_outputs_are_not_inputs(args)
        code = int(args.run(args) or 0)
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        _silence_stdout()
        return BROKEN_PIPE_STATUS
    except (FormatError, InputError) as err:
        print(f"reconfig {args.command}: error: {err}", file=sys.stderr)
        return 2
    except FileNotFoundError as err:
        print(f"reconfig {args.command}: error: {err.filename}: no such file", file=sys.stderr)
        return 2
    except OSError as err:
        where = f"{err.filename}: " if err.filename else ""
        print(f"reconfig {args.command}: error: {where}{err.strerror or err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        print(f"reconfig {args.command}: interrupted" + (f"; {err}" if str(err) else ""), file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
