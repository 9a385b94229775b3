"""Polish: from a near-rank-one SDP point to a point that satisfies the BMI itself.

Algorithm 1 stops when every lifted block has rank one to ``rank_tolerance`` (1e-6); on
linearised cones that takes 5-10 SDPs, most of them spent closing a gap that is already
small after one or two. Near a solution the bilinear constraints are close to their
first-order expansion, so a few Newton-type steps reach the feasible set directly.

Each step is the Gauss-Newton (Levenberg-Marquardt) step with the cones kept: at the
current point x, with e the residuals of the expanded equality rows,

    min_d  |e|^2 + damping |d|^2,  then x <- x + d
    s.t.   e = h(x) + J_h(x) d              (equalities, as least squares)
           g(x) + J_g(x) d in K             (inequalities, Lorentz cones, PSD)

a convex QP over cones, solved by Clarabel. Why this and not a plain projected Newton
step: equalities as least squares never make the step infeasible when some are
redundant (a rotation's edges and their Gram rows), while inequalities, Lorentz cones and
PSD matrices stay hard, which a projection would have to treat one cone type at a time.
The damping is small (Gauss-Newton converges quadratically on the equalities) but keeps
the step bounded where J_h loses rank. The structure (which rows, which Jacobian
entries) is fixed by the program, so Clarabel's problem is set up once per program and
each step only updates numbers.

A step that does not cut the worst violation by ``min_progress`` ends the polish: the
caller keeps iterating Algorithm 1. The result is only a candidate: what ``polish``
returns satisfies the program to ``tolerance`` (every row, eigenvalues of every PSD
matrix), and the caller still judges it by its own independent check.
"""

import weakref

import clarabel
import numpy as np
import scipy.sparse as sp

from .program import BilinearProgram

_SQRT2 = np.sqrt(2.0)
_KINDS = ("zero", "nonnegative", "lorentz", "psd")
_STEP_FRACTIONS = (1.0, 0.5, 0.25, 0.125)


class Polisher:
    """Gauss-Newton steps with cones on one ``BilinearProgram``, set up once."""

    def __init__(self, program, damping=1e-6):
        self.program = program
        self.num_variables = n = program.num_variables
        by_kind = {kind: [c for c in program.constraints if c.kind == kind] for kind in _KINDS}
        constants, linear, quadratic, scales = [], [], [], []
        self._blocks = []  # (kind, first row, length, matrix size) per cone
        for kind in _KINDS:
            for constraint in by_kind[kind]:
                first = len(constants)
                size = constraint.size
                row_scales = (_svec_scales(size) if kind == "psd"
                              else [1.0] * len(constraint.rows))
                for row, scale in zip(constraint.rows, row_scales):
                    r = len(constants)
                    constants.append(row.constant * scale)
                    linear.extend((r, i, c * scale) for i, c in row.linear.items())
                    quadratic.extend((r, i, j, c * scale)
                                     for (i, j), c in row.quadratic.items())
                    scales.append(scale)
                self._blocks.append((kind, first, len(constraint.rows), size))
        self.num_rows = m = len(constants)
        self._constants = np.array(constants)
        lin = np.array(linear, dtype=float).reshape(-1, 3)
        quad = np.array(quadratic, dtype=float).reshape(-1, 4)
        self._lin_r, self._lin_i = lin[:, 0].astype(int), lin[:, 1].astype(int)
        self._lin_v = lin[:, 2]
        self._q_r, self._q_i, self._q_j = (quad[:, k].astype(int) for k in range(3))
        self._q_v = quad[:, 3]
        self._num_zero = sum(length for kind, _, length, _ in self._blocks if kind == "zero")
        # Jacobian entries in a fixed order: linear, then d/dx_i, then d/dx_j of products.
        rows = np.concatenate([self._lin_r, self._q_r, self._q_r])
        cols = np.concatenate([self._lin_i, self._q_i, self._q_j])
        keys = cols * m + rows  # CSC order: by column, then by row
        unique, self._slot = np.unique(keys, return_inverse=True)
        self._jac_rows, jac_cols = unique % m, unique // m
        # A = [-J, -[I; 0]] in CSC, built by hand so that explicit zeros stay in the
        # pattern (Clarabel's update() needs the same nonzeros every step).
        k = self._num_zero
        per_column = np.bincount(jac_cols, minlength=n)
        self._indptr = np.concatenate([[0], np.cumsum(per_column),
                                       len(unique) + np.arange(1, k + 1)])
        self._indices = np.concatenate([self._jac_rows, np.arange(k)])
        self.num_jacobian_entries = len(unique)
        self._objective = sp.diags(np.concatenate([np.full(n, damping), np.ones(k)]),
                                   format="csc")
        self._solver = None

    # -- evaluating the program --------------------------------------------------------

    def values(self, x):
        """Every row of the program at x (PSD rows in scaled svec order)."""
        values = self._constants.copy()
        np.add.at(values, self._lin_r, self._lin_v * x[self._lin_i])
        np.add.at(values, self._q_r, self._q_v * x[self._q_i] * x[self._q_j])
        return values

    def jacobian_entries(self, x):
        """Nonzeros of d rows / dx in the order of the fixed sparsity pattern."""
        entries = np.concatenate([self._lin_v, self._q_v * x[self._q_j],
                                  self._q_v * x[self._q_i]])
        return np.bincount(self._slot, weights=entries, minlength=self.num_jacobian_entries)

    def violation(self, x, values=None):
        """Largest violation of any row or cone at x; PSD by the smallest eigenvalue."""
        values = self.values(x) if values is None else values
        worst = 0.0
        for kind, first, length, size in self._blocks:
            block = values[first:first + length]
            if kind == "zero":
                worst = max(worst, float(np.max(np.abs(block))))
            elif kind == "nonnegative":
                worst = max(worst, -float(np.min(block)))
            elif kind == "lorentz":
                worst = max(worst, float(np.linalg.norm(block[1:]) - block[0]))
            else:
                worst = max(worst, -float(np.linalg.eigvalsh(_svec_matrix(block, size))[0]))
        return worst

    # -- stepping ----------------------------------------------------------------------

    def polish(self, x, tolerance=1e-7, max_steps=6, min_progress=0.7):
        """Return (a point within ``tolerance`` of feasible near ``x``, or None; steps).

        Each Gauss-Newton step d is taken as far as x + d, x + d/2, x + d/4 or x + d/8,
        whichever violates least (far from the solution the full step overshoots). None
        when a step fails (Clarabel does not solve the QP), when none of them cuts the
        violation by ``min_progress``, or when ``max_steps`` are spent.
        """
        x = np.array(x, dtype=float)
        if x.shape != (self.num_variables,):
            raise ValueError(f"x has shape {x.shape}, the program {self.num_variables} "
                             "variables")
        worst = self.violation(x)
        for step in range(max_steps + 1):
            if worst <= tolerance:
                return x, step
            if step == max_steps:
                break
            target = self._step(x, worst)
            if target is None:
                break
            trials = [x + fraction * (target - x) for fraction in _STEP_FRACTIONS]
            violations = [self.violation(trial) for trial in trials]
            best = int(np.argmin(violations))
            if not violations[best] <= min_progress * worst:
                break
            x, worst = trials[best], violations[best]
        return None, step

    def _step(self, x, worst):
        """One Gauss-Newton step: variables (d, e), y = x + d, e the equality errors.

        The objective is divided by worst^2 so that it is O(1) whatever the violation:
        Clarabel's gap tolerances are absolute, and |e|^2 ~ 1e-10 would be lost in them.
        """
        k = self._num_zero
        data = np.concatenate([-self.jacobian_entries(x), -np.ones(k)])
        # Row r of the step is values[r] + J[r] d: A (d, e) + s = b, s in the cone.
        b = self.values(x)
        P = self._objective / max(worst, 1e-12) ** 2
        if self._solver is None:
            self._setup(P, data, b)
        else:
            self._solver.update(P=P.data, A=data, b=b)
        result = self._solver.solve()
        if str(result.status) not in ("Solved", "AlmostSolved"):
            return None
        return x + np.array(result.x[:self.num_variables])

    def _setup(self, P, data, b):
        n, k = self.num_variables, self._num_zero
        A = sp.csc_matrix((data, self._indices, self._indptr), shape=(self.num_rows, n + k))
        cones = [clarabel.ZeroConeT(k)] if k else []
        for kind, _, length, size in self._blocks:
            if kind == "nonnegative":
                cones.append(clarabel.NonnegativeConeT(length))
            elif kind == "lorentz":
                cones.append(clarabel.SecondOrderConeT(length))
            elif kind == "psd":
                cones.append(clarabel.PSDTriangleConeT(size))
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        # Both would change the problem Clarabel holds and forbid update().
        settings.presolve_enable = False
        settings.chordal_decomposition_enable = False
        settings.input_sparse_dropzeros = False
        settings.direct_solve_method = "faer"
        settings.max_threads = 1
        settings.max_iter = 50
        settings.tol_gap_abs = settings.tol_gap_rel = 1e-10
        self._solver = clarabel.DefaultSolver(P, np.zeros(n + k), A, b, cones, settings)


_POLISHERS = weakref.WeakKeyDictionary()


def polisher_for(program):
    """The one ``Polisher`` of ``program`` (set up on first use, dropped with it)."""
    if not isinstance(program, BilinearProgram):
        raise TypeError("polisher_for needs a BilinearProgram")
    if program not in _POLISHERS:
        _POLISHERS[program] = Polisher(program)
    return _POLISHERS[program]


def _svec_scales(size):
    return [1.0 if i == j else _SQRT2 for j in range(size) for i in range(j + 1)]


def _svec_matrix(block, size):
    matrix = np.zeros((size, size))
    t = 0
    for j in range(size):
        for i in range(j + 1):
            matrix[i, j] = matrix[j, i] = block[t] / (1.0 if i == j else _SQRT2)
            t += 1
    return matrix
