"""What every subcommand shares: progress on stderr, Ctrl-C as cancel, writing JSON."""

import _thread
import json
import os
import signal
import sys
import threading
import time

from ..errors import InputError
from ..status import Status

EXIT_OK, EXIT_NO_RESULT = 0, 1


class ProgressLine:
    """One status line on stderr, redrawn in place on a terminal, throttled otherwise."""

    def __init__(self, stream=None, interval=1.0):
        self.stream = stream or sys.stderr
        self.interactive = self.stream.isatty()
        self.interval = interval
        self._last = 0.0
        self._width = 0

    def show(self, text, force=False):
        now = time.monotonic()
        if self.interactive:
            self.stream.write("\r" + text.ljust(self._width))
            self._width = len(text)
        elif force or now - self._last >= self.interval:
            self.stream.write(text + "\n")
        else:
            return
        self._last = now
        self.stream.flush()

    def close(self, text):
        self.show(text, force=True)
        if self.interactive:
            self.stream.write("\n")
            self.stream.flush()


class StickyInterrupt:
    """The SIGINT handler outside a solve: a Ctrl-C that cannot be lost.

    trimesh's imports and some of its methods catch BaseException, so a KeyboardInterrupt
    raised inside them vanishes and a mesh load would go on for seconds. Until ``caught``
    is called (or the context ends), the interrupt is raised again every RETRY seconds.
    """

    RETRY = 0.1

    def __init__(self):
        self.pending = threading.Event()

    def __enter__(self):
        self._previous = signal.signal(signal.SIGINT, self)
        return self

    def __exit__(self, *exc):
        self.pending.clear()
        signal.signal(signal.SIGINT, self._previous)

    def __call__(self, *_):
        self.pending.set()
        timer = threading.Timer(self.RETRY, self._again)
        timer.daemon = True
        timer.start()
        raise KeyboardInterrupt

    def _again(self):
        if self.pending.is_set():
            _thread.interrupt_main()

    def caught(self):
        self.pending.clear()


class CancelOnInterrupt:
    """While active, Ctrl-C asks the solver to stop after its current SDP.

    The solver polls only before each SDP; what runs between polls (a grasp's
    verification: collision checks, exact Q1) would keep the run going for up to a minute.
    So GRACE seconds after the first Ctrl-C, or at a second one, the run is interrupted
    where it is: ``run`` then returns None.
    """

    GRACE = 1.0

    def __init__(self):
        self.requested = threading.Event()
        self._timer = None

    def __enter__(self):
        self._previous = signal.signal(signal.SIGINT, self._interrupt)
        return self

    def __exit__(self, *exc):
        if self._timer is not None:
            self._timer.cancel()
        signal.signal(signal.SIGINT, self._previous)

    def _interrupt(self, *_):
        if self.requested.is_set():
            raise KeyboardInterrupt
        self.requested.set()
        self._timer = threading.Timer(self.GRACE, _thread.interrupt_main)
        self._timer.daemon = True
        self._timer.start()

    def should_stop(self):
        return self.requested.is_set()

    def run(self, solve):
        """Return ``solve()``, or None if Ctrl-C interrupted it before it returned."""
        try:
            return solve()
        except KeyboardInterrupt:
            return None

    def finish(self, result):
        """Mark a result that returned after Ctrl-C cancelled: never converged then."""
        if self.requested.is_set() and result.status == Status.CONVERGED:
            result.status = Status.CANCELLED
            result.message = f"cancelled on request (Ctrl-C), after: {result.message}"
        return result


def cancelled_result(result):
    """Mark ``result`` (of nothing yet) as what Ctrl-C leaves when it interrupts the solve."""
    result.status = Status.CANCELLED
    result.message = "cancelled on request (Ctrl-C) before a verified result"
    return result


def read_json(path, flag):
    """Parse a JSON file named on the command line; a bad one is an InputError of ``flag``.

    A key given twice in one object is an error too (json keeps the last one silently).
    """
    def unique(pairs):
        keys = [key for key, _ in pairs]
        for key in keys:
            if keys.count(key) > 1:
                raise InputError(flag, f"{path}: key {key!r} is given twice in one object")
        return dict(pairs)

    try:
        with open(path, encoding="utf-8") as stream:
            return json.load(stream, object_pairs_hook=unique)
    except OSError as error:
        raise InputError(flag, f"cannot read {path}: {error.strerror}") from None
    except UnicodeDecodeError:
        raise InputError(flag, f"{path} is not a text file (not UTF-8): expected JSON") from None
    except json.JSONDecodeError as error:
        raise InputError(flag, f"{path} is not JSON: {error}") from None


def check_writable(path, flag):
    """Raise InputError now, not after the solve, when the file ``path`` cannot be written.

    It opens the file for writing (os.access allows everything to root) and removes it
    again if it did not exist; an existing file is left as it was.
    """
    if path is None:
        return
    existed = os.path.exists(path)
    try:
        with open(path, "a" if existed else "x"):
            pass
    except OSError as error:
        raise InputError(flag, f"cannot write {path!r}: {error.strerror}") from None
    if not existed:
        os.remove(path)


def check_writable_dir(path, names, flag):
    """check_writable for the files ``names`` in the directory ``path``, made if missing.

    Directories it had to make are removed again.
    """
    made, parent = [], os.path.abspath(path)
    while not os.path.exists(parent):
        made.append(parent)
        parent = os.path.dirname(parent)
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as error:
        raise InputError(flag, f"cannot make the directory {path!r}: {error.strerror}") \
            from None
    try:
        for name in names:
            check_writable(os.path.join(path, name), flag)
    finally:
        for directory in made:
            os.rmdir(directory)


def write_json(data, path):
    """Write the result JSON to ``path``, or to stdout without one."""
    text = json.dumps(data, indent=2) + "\n"
    if path is None:
        sys.stdout.write(text)
    else:
        with open(path, "w") as stream:
            stream.write(text)


def add_solver_argument(parser):
    parser.add_argument("--solver", help="overrides the problem's solver: clarabel-direct "
                                         "(Clarabel's own API) or a cvxpy solver (SCS, "
                                         "CLARABEL, MOSEK, ...)")


def with_solver(problem, solver):
    """Return the problem with ``--solver`` in place of its own solver, if one is given."""
    if solver is None:
        return problem
    import dataclasses

    from ..planner.schema import solver_name
    try:
        return dataclasses.replace(problem, solver=solver_name(solver))
    except InputError as error:
        raise InputError("--solver", error.reason) from None


def describe_progress(progress):
    parts = [f"{progress.phase}: iteration {progress.iteration}",
             f"SDP calls {progress.sdp_calls}"]
    if progress.rank_residual is not None:
        parts.append(f"rank residual {progress.rank_residual:.2e}")
    if progress.lower_bound is not None:
        parts.append(f"Q1 >= {progress.lower_bound:.4g}")
    if progress.q1 is not None:
        parts.append(f"Q1 {progress.q1:.4g}")
    parts.append(f"{progress.elapsed_seconds:.2f} s")
    return ", ".join(parts)
