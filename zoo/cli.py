"""The zoo's command line (``python -m hdt_agent.zoo``, or the ``hdt-zoo`` script).

``datasets list|make|info``   local Minari datasets
``algos``                     the algorithms and variants, one line each
``benchmark``                 HDT vs DT vs BC: train, evaluate, tabulate, plot
                              (``--storage URL --worker``: a grid shared by workers)
``summarize``                 tabulate finished runs, or the records committed of them
``tune``                      Optuna search of an algorithm's hyper-parameters
``train|eval``                one run of the benchmark, or its evaluation
``relabel RUN --as ALGO``     copy a run to a variant that gives it the same identity
``diagnose RUN``              which inputs a run's policy uses; oracle sub-goals
``quickstart``                HDT on goal-observed PointMaze UMaze in a minute
``wrapper-study``             PPO on a task, raw and with HDT's sub-goals
``bc-check``                  our BC against imitation's BC on the same data
``dt-check``                  our DT against d3rlpy's DT on the same data
"""

from __future__ import annotations

import argparse
import sys

from hdt_agent.zoo import benchmark, diagnose, dt_check, imitation_check, quickstart, tune
from hdt_agent.zoo.datasets import commands as datasets

__all__ = ["main"]

# Each module adds its commands, with their parsers beside their code (rl-zoo3's way).
COMMAND_MODULES = (datasets, quickstart, benchmark, diagnose, tune, imitation_check, dt_check)


def build_parser() -> argparse.ArgumentParser:
    """The zoo's parser, with every command of :data:`COMMAND_MODULES`."""
    parser = argparse.ArgumentParser(prog="python -m hdt_agent.zoo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    for module in COMMAND_MODULES:
        module.add_commands(commands)
    # Parsed by the study's own parser (an argparse REMAINDER would take no leading option).
    commands.add_parser("wrapper-study", add_help=False,
                        help="PPO on a task, raw and with HDT's sub-goals "
                             "(wrapper-study -h for its options)")
    return parser


def main(argv: list[str] | None = None) -> None:
    """Entry point of ``python -m hdt_agent.zoo`` and the ``hdt-zoo`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["wrapper-study"]:
        from hdt_agent.zoo.wrapper_study import main as study

        study(argv[1:])
        return
    args = build_parser().parse_args(argv)
    args.argv = argv
    try:
        args.handler(args)
    except args.user_errors as error:  # the user's to fix: the message alone, no traceback
        raise SystemExit(error.args[0] if isinstance(error, KeyError) else str(error)) from None


if __name__ == "__main__":
    main(sys.argv[1:])
