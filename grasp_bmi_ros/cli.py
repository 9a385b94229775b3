"""grasp-bmi: plan, optimize, ik and reachability from the command line.

Exit codes: 0 a verified result, 1 no result (infeasible, not converged, cancelled),
2 bad input (one line on stderr naming the field).
"""

import argparse
import sys

from .commands import ik, optimize, plan, reachability
from .errors import InputError

# Each registers its arguments only; what it runs is imported when it runs, so that
# --help and a sphere's plan do not pay for trimesh, yourdfpy or matplotlib.
COMMANDS = (plan, optimize, ik, reachability)

EXIT_BAD_INPUT = 2


class _OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr, like every other bad input."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {message}\n")


def build_parser():
    parser = _OneLineParser(prog="grasp-bmi", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True,
                                     parser_class=_OneLineParser)
    for command in COMMANDS:
        command.register(commands)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except InputError as error:
        print(f"grasp-bmi: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
