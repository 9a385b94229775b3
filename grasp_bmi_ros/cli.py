"""grasp-bmi: plan, optimize, ik and reachability from the command line.

Exit codes: 0 a verified result, 1 no result (infeasible, not converged, cancelled),
2 bad input (one line on stderr naming the field).
"""

import argparse
import re
import sys

from .commands import ik, optimize, plan, reachability
from .commands.common import StickyInterrupt
from .errors import InputError

# Each registers its arguments only; what it runs is imported when it runs, so that
# --help and a sphere's plan do not pay for trimesh, yourdfpy or matplotlib.
COMMANDS = (plan, optimize, ik, reachability)

EXIT_NO_RESULT, EXIT_BAD_INPUT = 1, 2

# argparse takes "-0.3,0.2,0.3" for an option (it knows only plain negative numbers), so
# "--target -0.3,0.2,0.3" would lack its value; such a word after an option is its value.
_NEGATIVE_VALUE = re.compile(r"-\.?[0-9]")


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


def glue_negative_values(argv):
    """Join ``--flag -0.3,...`` into ``--flag=-0.3,...``, which argparse reads as meant."""
    glued = []
    for word in argv:
        if glued and _NEGATIVE_VALUE.match(word) and glued[-1].startswith("--") \
                and "=" not in glued[-1]:
            glued[-1] = f"{glued[-1]}={word}"
        else:
            glued.append(word)
    return glued


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(glue_negative_values(argv))
    with StickyInterrupt() as interrupt:
        try:
            return args.func(args)
        except InputError as error:
            print(f"grasp-bmi: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            interrupt.caught()
            # Ctrl-C before there is anything to report (loading a mesh, a robot, ...).
            print(f"grasp-bmi: {args.command}: cancelled (Ctrl-C)", file=sys.stderr)
            return EXIT_NO_RESULT


if __name__ == "__main__":
    sys.exit(main())
