"""``grasp-bmi optimize``: raise a grasp's certified Q1 by Algorithm 2 or 3 (Section 3.3)."""

from pathlib import Path

from ..errors import InputError
from .common import (EXIT_NO_RESULT, EXIT_OK, CancelOnInterrupt, ProgressLine,
                     add_solver_argument, cancelled_result, check_writable, describe_progress,
                     read_json, with_solver)
from .ik import write_result
from ..status import Status


def register(subparsers):
    parser = subparsers.add_parser("optimize", help="optimise a verified grasp's Q1 "
                                                    "(SOS lower bound, exact Q1 per iteration)")
    parser.add_argument("--problem", required=True, help="problem YAML file")
    parser.add_argument("--method", default="alternation",
                        help="alternation (Algorithm 2) or binary-search (Algorithm 3) "
                             "(default: %(default)s)")
    parser.add_argument("--iterations", type=int, default=20,
                        help="iterations of the algorithm (default: %(default)s)")
    parser.add_argument("--start", help="start from this result JSON (of plan or optimize) "
                                        "instead of planning a grasp")
    parser.add_argument("--out", help="result JSON file (default: stdout)")
    parser.add_argument("--plot", help="write a 3-D picture of the optimised grasp to this PNG")
    parser.add_argument("--progress-plot", help="write the Q1 history (Fig. 17) to this PNG")
    add_solver_argument(parser)
    parser.set_defaults(func=run)


def run(args):
    from ..planner.files import load_problem
    from ..planner.optimization import optimize
    from ..planner.search import ALGORITHMS
    from ..planner.synthesis import new_result

    if args.method not in ALGORITHMS:
        raise InputError("--method", f"must be one of {', '.join(ALGORITHMS)}, "
                         f"got {args.method!r}")
    if args.iterations < 1:
        raise InputError("--iterations", f"must be at least 1, got {args.iterations}")
    for path, flag in ((args.out, "--out"), (args.plot, "--plot"),
                       (args.progress_plot, "--progress-plot")):
        check_writable(path, flag)
    problem = with_solver(load_problem(args.problem), args.solver)
    start = None if args.start is None else read_json(args.start, "--start")
    line = ProgressLine()
    with CancelOnInterrupt() as cancel:
        result = cancel.run(lambda: optimize(problem, args.method, args.iterations,
                                             lambda p: line.show(describe_progress(p)),
                                             cancel.should_stop, start))
    result = cancel.finish(result or cancelled_result(new_result(problem)))
    bound = (f", Q1 >= {result.q1_lower_bound:.4g}" if result.q1_lower_bound is not None
             else "")
    line.close(f"optimize: {result.status}{bound}, {result.sdp_calls} SDP calls, "
               f"{result.total_seconds:.2f} s. {result.message}")
    write_result(result.to_dict(), args.out)
    if cancel.requested.is_set():
        return EXIT_NO_RESULT
    if args.plot:
        from ..plotting import plot_grasp
        plot_grasp(problem, result, args.plot)
    if args.progress_plot and result.history:
        from ..plot_history import plot_q1_history
        # The title names the problem and the method: pictures get separated from runs.
        plot_q1_history(result.history, args.progress_plot,
                        f"{Path(args.problem).name}: {args.method}, "
                        f"{problem.object.type}, {problem.contacts} contacts")
    return EXIT_OK if result.status == Status.CONVERGED else EXIT_NO_RESULT
