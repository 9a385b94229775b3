"""The same rank relaxation as a cvxpy problem, for any conic solver cvxpy has installed.

``SemidefiniteRelaxation`` hands its cones, A and b to Clarabel directly (the fast path).
With another ``solver`` it hands them here: the constraints s = b - A z in K are written
once as a cvxpy problem, with the cost q and the constants b as Parameters, so the
problem is disciplined parametrised (DPP) and cvxpy compiles it once; a re-solve with a
new cost (or new tagged constants) only maps the parameters into the solver's data. This
is how MOSEK (the paper's solver), SCS, or Clarabel through cvxpy solve the relaxation.
The dual values come back in the direct path's layout, so an infeasible relaxation's
Farkas certificate is re-checked by the same ``certificate_holds``.

Imported only when such a solver is asked for: cvxpy takes 0.7 s to import.
"""

import time
import warnings

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from ..status import Status
from .relaxation import svec_scales

_FEASIBLE = {cp.OPTIMAL, cp.OPTIMAL_INACCURATE}
_INFEASIBLE = {cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE}


def sdp_solvers() -> list[str]:
    """Name the installed cvxpy solvers that take PSD constraints (the relaxation's blocks)."""
    from cvxpy.reductions.solvers.defines import SOLVER_MAP_CONIC
    return sorted(name for name in cp.installed_solvers() if name in SOLVER_MAP_CONIC
                  and _takes_psd(SOLVER_MAP_CONIC[name]))


def _takes_psd(solver):
    # cvxpy's conic solvers list the PSD cone as PSD or SvecPSD (its own svec form).
    return any(issubclass(kind, cp.constraints.PSD) or kind.__name__ == "SvecPSD"
               for kind in solver.SUPPORTED_CONSTRAINTS)


class CvxpyRelaxation:
    """min q' z s.t. b - A z in K (cones as ``SemidefiniteRelaxation`` lists them)."""

    def __init__(self, A: sp.spmatrix, b: np.ndarray, cone_specs: list[tuple[str, int]],
                 solver: str):
        if solver not in sdp_solvers():
            raise ValueError(f"{solver!r} is not an installed cvxpy solver that takes SDPs "
                             f"({', '.join(sdp_solvers())})")
        self.solver = solver
        self.cone_specs = cone_specs
        self._z = cp.Variable(A.shape[1])
        self._q = cp.Parameter(A.shape[1])
        self._b = cp.Parameter(len(b), value=np.asarray(b, dtype=float))
        s = self._b - sp.csr_matrix(A) @ self._z
        self._constraints, start = [], 0
        for kind, dim in cone_specs:
            length = _block_length(kind, dim)
            self._constraints.append(_cone_constraint(kind, dim, s[start:start + length]))
            start += length
        self._problem = cp.Problem(cp.Minimize(self._q @ self._z), self._constraints)

    def update_constants(self, b: np.ndarray) -> None:
        """Replace b (the rows tagged constants live in)."""
        self._b.value = np.asarray(b, dtype=float)

    def solve(self, q: np.ndarray) -> tuple:
        """Return (status, solver status, z, y, seconds, iterations) of min q' z.

        y is the dual in the direct path's layout (one entry per row of A, in K*): at an
        infeasible relaxation, the Farkas certificate the caller re-checks.
        """
        self._q.value = np.asarray(q, dtype=float)
        # Timed around the whole call: mapping the parameters into the solver's data is
        # part of what this path costs per SDP.
        start = time.perf_counter()
        try:
            with warnings.catch_warnings():
                # "Solution may be inaccurate": the status says so (OPTIMAL_INACCURATE is
                # taken as Clarabel's AlmostSolved is); a grasp is verified on its own.
                warnings.simplefilter("ignore", UserWarning)
                self._problem.solve(solver=self.solver)
        except cp.SolverError as error:
            return Status.FAILED, f"SolverError: {error}", None, None, \
                time.perf_counter() - start, 0
        seconds = time.perf_counter() - start
        solver_status = str(self._problem.status)
        if solver_status in _FEASIBLE:
            status = Status.FEASIBLE
        elif solver_status in _INFEASIBLE:
            status = Status.INFEASIBLE
        else:
            status = Status.FAILED
        z = self._z.value
        iterations = self._problem.solver_stats.num_iters or 0
        return status, solver_status, z, self._dual(), seconds, int(iterations)

    def _dual(self):
        """Return the constraints' dual values as one vector y over the rows of A, or None."""
        blocks = []
        for (kind, dim), constraint in zip(self.cone_specs, self._constraints):
            value = constraint.dual_value
            if value is None:
                return None
            if kind == "zero":
                # cvxpy's Lagrangian adds nu'(b - A z) for an equality, the direct path's
                # subtracts y's: the same certificate with the opposite sign.
                blocks.append(-np.ravel(value))
            elif kind == "lorentz":
                blocks.append(np.concatenate([np.ravel(v) for v in value]))
            elif kind == "psd":
                blocks.append(_svec(np.asarray(value), dim))
            else:
                blocks.append(np.ravel(value))
        return np.concatenate(blocks)


def _block_length(kind, dim):
    return dim * (dim + 1) // 2 if kind == "psd" else dim


def _cone_constraint(kind, dim, block):
    if kind == "zero":
        return block == 0
    if kind == "nonnegative":
        return block >= 0
    if kind == "lorentz":
        return cp.SOC(block[0], block[1:])
    # svec (column-major upper triangle, off-diagonals times sqrt(2)) to the matrix.
    rows, cols, vals = [], [], []
    scales = svec_scales(dim)
    t = 0
    for j in range(dim):
        for i in range(j + 1):
            for r in {i + j * dim, j + i * dim}:
                rows.append(r)
                cols.append(t)
                vals.append(1.0 / scales[t])
            t += 1
    unpack = sp.csr_matrix((vals, (rows, cols)), shape=(dim * dim, t))
    return cp.reshape(unpack @ block, (dim, dim), order="F") >> 0


def _svec(matrix, dim):
    """Return svec of a symmetric matrix, the layout of the direct path's PSD rows."""
    return np.array([matrix[i, j] for j in range(dim) for i in range(j + 1)]) \
        * svec_scales(dim)
