"""``grasp-bmi ik``: a point of a robot link reaches a target (Section 3.2 as a BMI)."""

import sys

from ..errors import InputError
from ..robots import DEFAULT_ROBOT
from .common import EXIT_NO_RESULT, EXIT_OK, CancelOnInterrupt, check_writable, write_json
from ..status import Status


def parse_vector(text, flag):
    """``x,y,z`` from the command line as a finite 3-vector, or InputError naming ``flag``."""
    from ..grasp.geometry import vector

    try:
        values = [float(part) for part in text.split(",")]
    except ValueError:
        raise InputError(flag, f"expected x,y,z, got {text!r}") from None
    return vector(values, 3, flag)


def write_result(data, path, flag="--out"):
    """write_json, with an unwritable path reported as bad input."""
    try:
        write_json(data, path)
    except OSError as error:
        raise InputError(flag, f"cannot write {path!r}: {error.strerror}") from None


def add_robot_arguments(parser):
    """--robot, --base-link, --link and --point, shared with ``reachability``."""
    parser.add_argument("--robot", default=DEFAULT_ROBOT,
                        help="URDF file or shipped robot name (default: %(default)s)")
    parser.add_argument("--base-link", help="root of the kinematic tree (default: the URDF's)")
    parser.add_argument("--link", help="link whose point must reach (default: palm)")
    parser.add_argument("--point", help="x,y,z of that point in the link frame "
                                        "(default: the centre of its collision box)")


def robot_point_fields(args):
    """Return the ``RobotPoint`` fields that ``add_robot_arguments`` read, as keywords."""
    return {"robot": args.robot, "base_link": args.base_link, "link": args.link,
            "point": None if args.point is None else tuple(parse_vector(args.point, "--point"))}


def add_relaxation_first_argument(parser):
    """--relaxation-first, shared with ``reachability``."""
    parser.add_argument("--relaxation-first", action="store_true",
                        help="the paper's path: the first relaxation before any local "
                             "solve (default: polish from the rest posture first)")


def register(subparsers):
    parser = subparsers.add_parser("ik", help="inverse kinematics by sequential SDP")
    add_robot_arguments(parser)
    parser.add_argument("--target", required=True, help="x,y,z in the base frame (metres)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the randomisation step")
    add_relaxation_first_argument(parser)
    parser.add_argument("--out", help="result JSON file (default: stdout)")
    parser.set_defaults(func=run)


def run(args):
    from ..planner.ik import IkOptions, IkProblem, solve_ik

    if args.seed < 0:
        raise InputError("--seed", f"must be at least 0, got {args.seed}")
    check_writable(args.out, "--out")
    problem = IkProblem(
        target=tuple(parse_vector(args.target, "--target")),
        options=IkOptions(seed=args.seed, local_first=not args.relaxation_first),
        **robot_point_fields(args),
    )
    with CancelOnInterrupt() as cancel:
        result = cancel.run(lambda: solve_ik(problem, cancel.should_stop))
    if result is None:  # Ctrl-C while the robot loaded or the program was built
        raise KeyboardInterrupt
    if cancel.requested.is_set():
        result.status, result.method = Status.CANCELLED, None
        result.message = f"cancelled on request (Ctrl-C); {result.message}"
    print(f"ik: {result.status}, {result.sdp_calls} SDP calls, {result.seconds:.3f} s. "
          f"{result.message}", file=sys.stderr)
    write_result(result.to_dict(), args.out)
    return EXIT_OK if result.status == Status.CONVERGED else EXIT_NO_RESULT
