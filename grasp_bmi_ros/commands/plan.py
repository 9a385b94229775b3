"""``grasp-bmi plan``: synthesize a force-closure grasp from a problem file."""

import dataclasses

from ..errors import InputError
from .common import (EXIT_NO_RESULT, EXIT_OK, CancelOnInterrupt, ProgressLine,
                     add_solver_argument, cancelled_result, check_writable, describe_progress,
                     with_solver, write_json)
from ..status import Status


def register(subparsers):
    parser = subparsers.add_parser("plan", help="synthesize a verified force-closure grasp")
    parser.add_argument("--problem", required=True, help="problem YAML file")
    parser.add_argument("--out", help="result JSON file (default: stdout)")
    parser.add_argument("--seed", type=int, help="overrides the problem's seed")
    parser.add_argument("--plot", help="write a 3-D picture of the grasp to this PNG")
    add_solver_argument(parser)
    parser.set_defaults(func=run)


def run(args):
    from ..planner.files import load_problem
    from ..planner.synthesis import new_result, plan

    for path, flag in ((args.out, "--out"), (args.plot, "--plot")):
        check_writable(path, flag)
    problem = load_problem(args.problem)
    if args.seed is not None:
        if args.seed < 0:
            raise InputError("--seed", f"must be at least 0, got {args.seed}")
        problem = dataclasses.replace(problem, seed=args.seed)
    problem = with_solver(problem, args.solver)
    line = ProgressLine()
    with CancelOnInterrupt() as cancel:
        result = cancel.run(lambda: plan(problem, lambda p: line.show(describe_progress(p)),
                                         cancel.should_stop))
    result = cancel.finish(result or cancelled_result(new_result(problem)))
    q1 = f", Q1 {result.q1:.4g}" if result.q1 is not None else ""
    line.close(f"plan: {result.status}{q1}, {result.sdp_calls} SDP calls, "
               f"{result.total_seconds:.2f} s. {result.message}")
    write_json(result.to_dict(), args.out)
    if args.plot and not cancel.requested.is_set():
        from ..plotting import plot_grasp
        plot_grasp(problem, result, args.plot)
    return EXIT_OK if result.status == Status.CONVERGED else EXIT_NO_RESULT
