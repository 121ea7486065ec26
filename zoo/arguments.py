"""What the zoo's commands share: argparse types, the one way a command is added, and the
command line a result records."""

from __future__ import annotations

import argparse
import difflib
from collections.abc import Callable
from typing import Any

__all__ = ["ALGO_HELP", "OVERWRITE_HELP", "add_command", "algo_name", "command_line",
           "positive_int"]

ALGO_HELP = "an algorithm of zoo/configs/variants.yml (hdt-zoo algos lists them)"
OVERWRITE_HELP = ("discard a run of another identity (budget, config, evaluation, dataset "
                  "files) found in a run's folder; without it such a folder is refused")

Command = Callable[[argparse.Namespace], None]


def add_command(commands: Any, name: str, run: Command, help: str,
                errors: tuple[type[Exception], ...] = (), **options: Any
                ) -> argparse.ArgumentParser:
    """Add subcommand ``name`` to ``commands`` (an ``add_subparsers`` result).

    :param run: called with the parsed arguments.
    :param help: one line for the command list.
    :param errors: the exceptions that are the user's to fix (a run folder of another
        identity, a missing file): the command line prints their message alone and exits 1,
        where any other exception keeps its traceback.
    :return: the command's parser, to add its arguments to.
    """
    parser = commands.add_parser(name, help=help, **options)
    parser.set_defaults(handler=run, user_errors=errors)
    return parser


def command_line(args: argparse.Namespace) -> str:
    """The command that gave ``args``, as a result records it (``python -m hdt_agent.zoo ...``)."""
    return " ".join(["python -m hdt_agent.zoo", *args.argv])


def algo_name(text: str) -> str:
    """An argparse type: the name of an algorithm in ``configs/variants.yml``."""
    from hdt_agent.zoo.variants import ALGOS

    if text in ALGOS:
        return text
    close = difflib.get_close_matches(text, ALGOS, n=3)
    raise argparse.ArgumentTypeError(
        f"unknown algorithm {text!r}" + (f" (did you mean {', '.join(close)}?)" if close else "")
        + "; `hdt-zoo algos` lists them")


def positive_int(text: str) -> int:
    """An argparse type: an integer of at least 1, else argparse's one-line usage error."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value
