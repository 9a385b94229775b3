"""The rank relaxation of a bilinear program (eq. 3-5), split into blocks by eq. 7.

Every product x_i x_j becomes a lifted variable X_ij. Variables that multiply each other
(directly or through a chain of products) form a connected component I_k of the
product graph (Section 2.3); each component gets its own block
M_k = [[X_{I_k I_k}, x_{I_k}], [x_{I_k}', 1]] >= 0 instead of one big M.

The SDP is handed to Clarabel once. Sequential iterations only change the linear cost,
through ``clarabel.DefaultSolver.update(q=...)``, so the KKT structure is never rebuilt.
With ``solver`` other than ``DIRECT_SOLVER`` the same cones, A and b go to a cvxpy
problem instead (``cvxpy_relaxation``), solved by that conic solver.
"""

from __future__ import annotations

from collections.abc import Callable
import functools
import time
from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..status import Status
from .polynomial import Quadratic
from .program import BilinearProgram

_SQRT2 = np.sqrt(2.0)
# The relaxation handed to Clarabel's own API; any other solver name is cvxpy's.
DIRECT_SOLVER = "clarabel-direct"
_FEASIBLE = {"Solved", "AlmostSolved"}
_INFEASIBLE = {"PrimalInfeasible", "AlmostPrimalInfeasible"}
# What ``solve(q, tolerance)`` loosens; infeasibility tolerances are never touched.
_TOLERANCES = ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio")
CLARABEL_CONES = {
    "zero": clarabel.ZeroConeT,
    "nonnegative": clarabel.NonnegativeConeT,
    "lorentz": clarabel.SecondOrderConeT,
    "psd": clarabel.PSDTriangleConeT,
}


def fixed_structure_settings() -> clarabel.DefaultSettings:
    """Clarabel settings for a problem built once and then only updated.

    Presolve and chordal decomposition would change the problem Clarabel holds and
    forbid update(). Measured on the SOS certificate (a 28 x 28 PSD block): faer on one
    thread is 1.6x faster than the default (faer on every core, too many for fronts this
    small) and 2.1x faster than qdldl. On the grasp relaxations (blocks of at most 11 x 11,
    163 x 108 to 1538 x 895) qdldl is 1-10% faster per SDP, but it moves the first
    relaxation's point enough to change which polishes succeed: on the peers' cube 1.28 ->
    1.31 SDPs per plan over 64 seeds (mesh 1.20 -> 1.11), no gain worth the change.
    """
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.presolve_enable = False
    settings.chordal_decomposition_enable = False
    settings.direct_solve_method = "faer"
    settings.max_threads = 1
    return settings


@dataclass
class SdpSolution:
    """One SDP call: the solver's status, the lifted point, and its cost in time."""

    status: Status  # FEASIBLE, INFEASIBLE, FAILED or CANCELLED
    solver_status: str
    z: np.ndarray
    solver_seconds: float
    solver_iterations: int
    infeasibility_certified: bool = False
    # The dual objective (Clarabel's -b'y): with status "Solved", a lower bound of the
    # minimum to the solver's tolerances, which the primal value q'z need not be.
    dual_objective: float | None = None


def _triangle_index(row, col):
    """Position of (row, col), row <= col, in the column-major upper triangle."""
    return col * (col + 1) // 2 + row


class SemidefiniteRelaxation:
    """The SDP relaxation of a ``BilinearProgram``, built once, re-solved with new costs."""

    def __init__(self, program: BilinearProgram, max_solver_iterations: int = 200,
                 solver: str = DIRECT_SOLVER):
        start = time.perf_counter()
        self.program = program
        n = program.num_variables
        self.components = _product_components(n, program.quadratic_monomials())
        self._component_of = {}
        self._offsets = []
        offset = n
        for k, members in enumerate(self.components):
            self._offsets.append(offset)
            for local, var in enumerate(members):
                self._component_of[var] = (k, local)
            offset += len(members) * (len(members) + 1) // 2
        self.num_lifted = offset
        # The column of each entry X_ij of each block in z, for draw_variables.
        moment_columns = []
        for start, members in zip(self._offsets, self.components):
            rows, cols = np.indices((len(members), len(members)))
            moment_columns.append(start + _triangle_index(np.minimum(rows, cols),
                                                          np.maximum(rows, cols)))
        self._draw_groups = _draw_groups(self.components, moment_columns)
        self._trace = self._trace_cost()
        self._lifted_cost = None  # (the program's cost, lift of it), on first use
        self._assemble()
        self.solver = solver
        self._cvxpy = None
        if solver != DIRECT_SOLVER:
            from .cvxpy_relaxation import CvxpyRelaxation
            self._cvxpy = CvxpyRelaxation(self._A, self._b, self._cone_specs, solver)
            self.build_seconds = time.perf_counter() - start
            return
        self._max_solver_iterations = max_solver_iterations
        self._build_solver()
        self.build_seconds = time.perf_counter() - start

    def _build_solver(self):
        settings = fixed_structure_settings()
        settings.max_iter = self._max_solver_iterations
        # Iterative refinement stays on: without it the linearised posture steps of grasp
        # optimisation end in InsufficientProgress.
        size = self.num_lifted
        self._solver = clarabel.DefaultSolver(
            sp.csc_matrix((size, size)), np.zeros(size), self._A, self._b,
            [CLARABEL_CONES[kind](dim) for kind, dim in self._cone_specs], settings,
        )
        self._tolerance = None

    # -- lifting -----------------------------------------------------------------------

    def lifted_column(self, i: int, j: int) -> int:
        """Column of X_ij in the lifted vector z = [x; svec-free entries of each X_k]."""
        ki, li = self._component_of[i]
        kj, lj = self._component_of[j]
        assert ki == kj, "products only occur inside a component"
        lo, hi = (li, lj) if li <= lj else (lj, li)
        return self._offsets[ki] + _triangle_index(lo, hi)

    def lift(self, expression: Quadratic) -> tuple[np.ndarray, float]:
        """(coefficients over z, constant) of a Quadratic with X_ij for x_i x_j."""
        coefficients = np.zeros(self.num_lifted)
        for i, c in expression.linear.items():
            coefficients[i] += c
        for (i, j), c in expression.quadratic.items():
            coefficients[self.lifted_column(i, j)] += c
        return coefficients, expression.constant

    def variables(self, z: np.ndarray) -> np.ndarray:
        """Return the program's variables x, read off a lifted point z = [x; ...]."""
        return np.array(z[:self.program.num_variables], dtype=float)

    def _assemble(self):
        rows, cols, vals, b, cones = [], [], [], [], []

        def emit(expressions, scales=None):
            # Clarabel wants A z + s = b with s in the cone; s = expression(z).
            for e_index, expression in enumerate(expressions):
                r = len(b)
                scale = 1.0 if scales is None else scales[e_index]
                for i, c in expression.linear.items():
                    rows.append(r)
                    cols.append(i)
                    vals.append(-c * scale)
                for (i, j), c in expression.quadratic.items():
                    rows.append(r)
                    cols.append(self.lifted_column(i, j))
                    vals.append(-c * scale)
                b.append(expression.constant * scale)

        by_kind = {"zero": [], "nonnegative": [], "lorentz": [], "psd": []}
        for constraint in self.program.constraints:
            by_kind[constraint.kind].append(constraint)
        self._tagged_rows = {}
        for kind in ("zero", "nonnegative"):
            first = len(b)
            for constraint in by_kind[kind]:
                if constraint.tag:
                    self._tagged_rows.setdefault(constraint.tag, []).extend(
                        range(len(b), len(b) + len(constraint.rows)))
                emit(constraint.rows)
            if len(b) > first:
                cones.append((kind, len(b) - first))
        for constraint in by_kind["lorentz"]:
            emit(constraint.rows)
            cones.append(("lorentz", len(constraint.rows)))
        for constraint in by_kind["psd"]:
            emit(constraint.rows, svec_scales(constraint.size))
            cones.append(("psd", constraint.size))
        for k, members in enumerate(self.components):
            self._emit_moment_block(k, members, rows, cols, vals, b)
            cones.append(("psd", len(members) + 1))
        self._A = sp.csc_matrix((vals, (rows, cols)), shape=(len(b), self.num_lifted))
        self._b = np.array(b)
        self._cone_specs = cones

    def _emit_moment_block(self, k, members, rows, cols, vals, b):
        """Rows of svec(M_k) (eq. 5 per component, eq. 7)."""
        m = len(members)
        for col in range(m + 1):
            for row in range(col + 1):
                r = len(b)
                scale = 1.0 if row == col else _SQRT2
                if col < m:
                    rows.append(r)
                    cols.append(self._offsets[k] + _triangle_index(row, col))
                    vals.append(-scale)
                    b.append(0.0)
                elif row < m:
                    rows.append(r)
                    cols.append(members[row])
                    vals.append(-scale)
                    b.append(0.0)
                else:
                    b.append(1.0)

    def update_constants(self, tag: str, constants) -> None:
        """Replace the constant terms of the constraints tagged ``tag`` (same order)."""
        rows = self._tagged_rows[tag]
        constants = np.asarray(constants, dtype=float).ravel()
        if len(constants) != len(rows):
            raise ValueError(f"tag {tag!r} has {len(rows)} rows, got {len(constants)} values")
        self._b[rows] = constants
        if self._cvxpy is not None:
            self._cvxpy.update_constants(self._b)
        else:
            self._solver.update(b=self._b)

    def tagged_constants(self) -> dict[str, np.ndarray]:
        """{tag: the constant terms its constraints have now}, after update_constants."""
        return {tag: self._b[rows].copy() for tag, rows in self._tagged_rows.items()}

    # -- solving -----------------------------------------------------------------------

    def solve(self, q: np.ndarray, tolerance: float | None = None,
              should_stop: Callable[[], bool] | None = None) -> SdpSolution:
        """Minimise q' z over the relaxation (only the cost changes between calls).

        ``tolerance`` loosens Clarabel's gap and feasibility tolerances for this call (an
        intermediate SDP whose point only seeds the next step) and turns iterative
        refinement off (measured: 20% faster per SDP, same points to that tolerance);
        None keeps the defaults. A loose call's "infeasible" or "failed" is only a hint:
        the caller re-solves tightly before it believes either.
        ``should_stop`` is polled after every interior-point iteration: one SDP of a
        robot problem takes seconds, too long to wait for a cancel. Status ``cancelled``
        when it stopped the solve. Through cvxpy, ``tolerance`` and
        ``max_solver_iterations`` are not used (its solvers' settings have no common
        names: each keeps its defaults) and a stop is seen before the solve only.
        """
        q = np.asarray(q, dtype=float)
        if self._cvxpy is not None:
            return self._solve_cvxpy(q, should_stop)
        if tolerance != self._tolerance:
            settings = self._solver.get_settings()
            defaults = clarabel.DefaultSettings()
            for name in _TOLERANCES:
                setattr(settings, name, getattr(defaults, name) if tolerance is None
                        else max(tolerance, getattr(defaults, name)))
            settings.iterative_refinement_enable = tolerance is None
            self._solver.update(settings=settings)
            self._tolerance = tolerance
        self._solver.update(q=q)
        if should_stop is not None:
            self._solver.set_termination_callback(lambda info: bool(should_stop()))
        # Timed here: Clarabel's own solve_time also counts its one-time setup, every call.
        start = time.perf_counter()
        try:
            result = self._solver.solve()
        except BaseException as error:  # a Rust panic is a BaseException (pyo3)
            if isinstance(error, (KeyboardInterrupt, SystemExit)):
                raise
            # The panicked solver panics on every later call: build a new one.
            self._build_solver()
            return SdpSolution(Status.FAILED, f"Clarabel panicked: {error}",
                               np.zeros(self.num_lifted), time.perf_counter() - start, 0)
        finally:
            if should_stop is not None:
                self._solver.unset_termination_callback()
        seconds = time.perf_counter() - start
        solver_status = str(result.status)
        z = np.array(result.x)
        if solver_status in _FEASIBLE:
            status = Status.FEASIBLE
        elif solver_status in _INFEASIBLE:
            status = Status.INFEASIBLE
        elif solver_status == "CallbackTerminated":
            status = Status.CANCELLED
        else:
            status = Status.FAILED
        certified = status == Status.INFEASIBLE and self.certificate_holds(np.array(result.z))
        return SdpSolution(status, solver_status, z, seconds, result.iterations, certified,
                           float(result.obj_val_dual))

    def _solve_cvxpy(self, q, should_stop):
        if should_stop is not None and should_stop():
            return SdpSolution(Status.CANCELLED, "cancelled before the solve",
                               np.zeros(self.num_lifted), 0.0, 0)
        status, solver_status, z, y, seconds, iterations = self._cvxpy.solve(q)
        certified = status == Status.INFEASIBLE and y is not None \
            and self.certificate_holds(y)
        z = np.zeros(self.num_lifted) if z is None else np.asarray(z, dtype=float)
        return SdpSolution(status, solver_status, z, seconds, iterations, certified)

    def minimize_cost(self, tolerance: float | None = None,
                      should_stop: Callable[[], bool] | None = None) -> SdpSolution:
        """Solve the relaxation with the program's own cost (``solve`` of it, lifted)."""
        return self.solve(self.lift(self.program.cost)[0], tolerance, should_stop)

    def certificate_holds(self, y: np.ndarray, tol: float = 1e-6) -> bool:
        """Check a solver's Farkas certificate ourselves: A'y = 0, b'y < 0, y in K*.

        Such a y proves the relaxation (hence the BMI) infeasible, independent of the
        solver's word: for any feasible z, 0 <= y's = y'(b - A z) = b'y < 0 is absurd.
        """
        gap = float(self._b @ y)
        if not gap < 0:
            return False
        y = y / -gap
        if np.max(np.abs(self._A.T @ y)) > tol * max(1.0, np.max(np.abs(y))):
            return False
        return _dual_cone_violation(y, self._cone_specs) <= tol * max(1.0, np.max(np.abs(y)))

    # -- reading solutions -------------------------------------------------------------

    def trace_cost(self) -> np.ndarray:
        """Cost vector of sum_k trace(X_k) (the trace heuristic of Algorithm 1)."""
        return self._trace.copy()

    def lifted_cost(self) -> tuple[np.ndarray, float]:
        """``lift`` of the program's cost, lifted again only when the cost is replaced."""
        cost = self.program.cost
        if self._lifted_cost is None or self._lifted_cost[0] is not cost:
            self._lifted_cost = (cost, self.lift(cost))
        coefficients, constant = self._lifted_cost[1]
        return coefficients.copy(), constant

    def _trace_cost(self):
        q = np.zeros(self.num_lifted)
        for k, members in enumerate(self.components):
            for local in range(len(members)):
                q[self._offsets[k] + _triangle_index(local, local)] = 1.0
        return q

    def draw_variables(self, z: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Return x read off z, each block's x_k drawn from N(x_k, X_k - x_k x_k').

        The randomisation of Section 2.3: one normal vector cut into blocks (the same
        numbers as one draw per block), one batched eigh per block size (the linearized
        cones have 20 blocks of 5 x 5), every index found at build time.
        """
        x = np.array(z[:self.program.num_variables], dtype=float)
        normal = rng.standard_normal(self._draw_groups[0] if self._draw_groups else 0)
        for members, columns, slots in self._draw_groups[1:]:
            means = z[members]
            spreads = z[columns] - means[:, :, None] * means[:, None, :]
            values, vectors = np.linalg.eigh(spreads)
            roots = vectors * np.sqrt(np.clip(values, 0.0, None))[:, None, :]
            x[members] = means + np.einsum("kij,kj->ki", roots, normal[slots])
        return x


def _draw_groups(components, moment_columns):
    """Return the draws' length, then (members, moment columns, draw slots) per size.

    For ``draw_variables``: blocks of one size, stacked, so that their moments are read
    off z and their draws made by one fancy index and one eigh each.
    """
    starts = np.cumsum([0] + [len(members) for members in components])
    groups = [int(starts[-1])]
    for size in sorted({len(members) for members in components}):
        chosen = [k for k, members in enumerate(components) if len(members) == size]
        groups.append((np.array([components[k] for k in chosen]),
                       np.array([moment_columns[k] for k in chosen]),
                       np.array([starts[k] + np.arange(size) for k in chosen])))
    return groups


def svec_scales(size: int) -> list[float]:
    """Row scales of svec: 1 on the diagonal, sqrt(2) off it (column-major upper triangle)."""
    return [1.0 if i == j else _SQRT2 for j in range(size) for i in range(j + 1)]


def _product_components(n, monomials):
    """Find the connected components of the product graph (Section 2.3)."""
    involved = sorted({i for ij in monomials for i in ij})
    if not involved:
        return []
    pairs = np.array(sorted(monomials), dtype=int).reshape(-1, 2)
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    groups = {}
    for var in involved:
        groups.setdefault(labels[var], []).append(var)
    return [np.array(members) for members in groups.values()]


def svec_to_matrix(block: np.ndarray, dim: int) -> np.ndarray:
    """Return the symmetric dim x dim matrix whose svec is ``block``."""
    rows, cols, scales = svec_indices(dim)
    matrix = np.empty((dim, dim))
    matrix[rows, cols] = matrix[cols, rows] = block / scales
    return matrix


@functools.lru_cache(maxsize=None)
def svec_indices(dim: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, columns, scales) of svec's entries: the upper triangle column by column."""
    rows = np.array([i for j in range(dim) for i in range(j + 1)], dtype=int)
    cols = np.array([j for j in range(dim) for _ in range(j + 1)], dtype=int)
    return rows, cols, np.where(rows == cols, 1.0, _SQRT2)


def _dual_cone_violation(y, cone_specs):
    """How far y is outside the dual cone (every cone used here is self-dual)."""
    worst = 0.0
    start = 0
    for kind, dim in cone_specs:
        length = dim * (dim + 1) // 2 if kind == "psd" else dim
        block = y[start:start + length]
        if kind == "psd":
            worst = max(worst, -float(np.linalg.eigvalsh(svec_to_matrix(block, dim))[0]))
        elif kind == "nonnegative":
            worst = max(worst, -float(np.min(block)))
        elif kind == "lorentz":
            worst = max(worst, float(np.linalg.norm(block[1:]) - block[0]))
        start += length
    return worst
