"""``grasp-bmi reachability``: the reachability map of Fig. 13 and 14 over a box."""

import json
import sys
import time

from ..errors import InputError
from .common import EXIT_OK, ProgressLine, check_writable_dir
from .ik import (add_relaxation_first_argument, add_robot_arguments, parse_vector,
                 robot_point_fields)

_BAR_WIDTH = 30
_FLAGS = {"samples": "--samples", "workers": "--workers", "box_size": "--box-size",
          "box_center": "--box-center", "ray_address": "--ray"}


def register(subparsers):
    parser = subparsers.add_parser("reachability",
                                   help="classify sample targets in a box (Fig. 13, 14)")
    add_robot_arguments(parser)
    parser.add_argument("--samples", type=int, required=True, help="number of targets")
    parser.add_argument("--box-center", required=True, help="x,y,z of the box centre (m)")
    parser.add_argument("--box-size", type=float, default=0.6, help="box edge (m)")
    parser.add_argument("--workers", type=int, default=1,
                        help="parallel processes (Ray actors with --ray)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the samples")
    add_relaxation_first_argument(parser)
    parser.add_argument("--ray", metavar="ADDRESS",
                        help="run the workers as actors on this Ray cluster ('auto', "
                             "'local', host:port)")
    parser.add_argument("--out", required=True, help="output directory")
    parser.set_defaults(func=run)


class ProgressBar:
    """``[####....] done/total, rate, time left`` on one line of stderr."""

    def __init__(self):
        self.line = ProgressLine()
        self.start = time.monotonic()

    def __call__(self, done, total):
        elapsed = time.monotonic() - self.start
        filled = int(_BAR_WIDTH * done / total)
        left = elapsed * (total - done) / done
        self.line.show(f"reachability [{'#' * filled}{'.' * (_BAR_WIDTH - filled)}] "
                       f"{done}/{total}, {done / elapsed:.1f}/s, {left:.0f} s left",
                       force=done == total)


def run(args):
    from ..planner.ik import IkOptions
    from ..planner.reachability import (CSV_NAME, HISTOGRAM_NAME, SCATTER_NAME,
                                        ReachabilityJob, run_reachability, write_outputs)

    if args.seed < 0:
        raise InputError("--seed", f"must be at least 0, got {args.seed}")
    job = ReachabilityJob(
        samples=args.samples,
        box_center=tuple(parse_vector(args.box_center, "--box-center")),
        box_size=args.box_size,
        seed=args.seed,
        workers=args.workers,
        ray_address=args.ray,
        options=IkOptions(local_first=not args.relaxation_first),
        **robot_point_fields(args),
    )
    try:
        job.validate()
    except InputError as error:
        # The job names its fields as the API does; here they came from these flags.
        flag = _FLAGS.get(error.field, error.field)
        raise InputError(flag, error.reason) from None
    check_writable_dir(args.out, (CSV_NAME, SCATTER_NAME, HISTOGRAM_NAME), "--out")
    bar = ProgressBar()
    reach_map = run_reachability(job, bar)
    try:
        paths = write_outputs(reach_map, job, args.out)
    except OSError as error:
        raise InputError("--out", f"cannot write to {args.out!r}: {error.strerror}") from None
    summary = reach_map.summary()
    counts = summary["counts"]
    bar.line.close(f"reachability: {counts['converged']} reachable, {counts['infeasible']} "
                   f"proved unreachable, {counts['not_converged']} undecided in "
                   f"{summary['wall_seconds']:.1f} s; {', '.join(map(str, paths.values()))}")
    json.dump(summary, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return EXIT_OK
