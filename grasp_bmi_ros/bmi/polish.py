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
The damping adapts as in Levenberg-Marquardt: small near the solution (Gauss-Newton,
quadratic convergence on the equalities), larger where a full step overshoots, which it
does from a point drawn about a first, wide relaxation. The structure (which rows, which
Jacobian entries) is fixed by the program, so Clarabel's problem is set up once per
program and each step only updates numbers.

A QP still costs 0.5-1 ms, most of it interior-point iterations for cones that are not
active. So a polish first takes Newton steps in numpy on only the rows that bind (the
equalities, the Lorentz cones and PSD eigenvalues that are violated, and the
inequalities that are violated or would be after the step), each the least-norm solution
of their linearisation; where those stop short (a changing active set, a poor
linearisation far from the solution; a singular one where a redundant bound touches the
solution set converges only linearly, hence _MAX_NEWTON_STEPS), the QPs start again from
the same point, so that every polish the QPs finish still finishes.

Inequalities the program marks implied (``Constraint.implied``) never bind in a Newton
step: at a solution of the other rows they hold, so near one they are violated about as
little as those rows are, and ``violation``, which accepts a point, still counts them: a
point that violates one beyond the tolerance is refused as any other. The QPs keep them
(far from a solution they steer).

Measured (16 seeds each, warm planner, CPU): on the nonlinear sphere 6 Newton steps and
no QP per plan instead of 5 QPs, polish 3.2 -> 1.3 ms; on the nonlinear mesh and cube,
where most polishes failed, they now succeed from the first relaxation: 1.25 and 1.06
SDPs per plan instead of 2.5 and 2.4.

When the damping has grown past MAX_DAMPING without progress, or a QP has no solution,
the polish gives up and the caller keeps iterating Algorithm 1. The result is only a
candidate: what ``polish`` returns satisfies the program to ``tolerance`` (every row,
eigenvalues of every PSD matrix), and the caller still judges it by its own independent
check.
"""

import weakref

import clarabel
import numpy as np
import scipy.linalg
from scipy.linalg import lapack
import scipy.sparse as sp

from .program import BilinearProgram
from .polynomial import QuadraticRows
from .relaxation import CLARABEL_CONES, fixed_structure_settings, svec_indices, svec_scales

_KINDS = ("zero", "nonnegative", "lorentz", "psd")
_STEP_FRACTIONS = (1.0, 0.5, 0.25, 0.125)
_FULL_STEP_PROGRESS = 0.25
# Levenberg-Marquardt damping of |d|^2 against |e|^2: start, floor, and where to give up.
INITIAL_DAMPING = 1e-3
MIN_DAMPING = 1e-8
MAX_DAMPING = 1e-1
# Clarabel's gap tolerance of a step's QP: rough while the violation is above _ROUGH_ABOVE.
_FINE_GAP, _ROUGH_GAP, _ROUGH_ABOVE = 1e-10, 1e-6, 1e-3
# After this many QPs a polish still above this fraction of its first violation is not
# in Gauss-Newton's quadratic phase, and gives up. Measured on 404 polishes of the peers
# problems (16 seeds each): every one that succeeded was below these marks, and they cut
# 18% of the QPs of those that failed (polyhedra and meshes, where most fail).
_PROGRESS_MARKS = {5: 0.3, 6: 0.1}
# Newton steps (``Polisher.newton``) before the QPs take over. Where a valid but
# redundant inequality touches an equality's surface at a single point (an ellipsoid's
# bound |D x| <= 1/a_min at its minor-axis poles), the violated row binding as an equality
# makes the linearisation singular there, and the last steps only cut the violation about
# 4x each (x^2 = 0). Measured on the polishes of 16 seeds: Newton finished 11 of 22 on the
# rotated ellipsoid with 10 steps, 18 with 16 (mesh 16 -> 18 of 26; sphere, cylinder, cube
# the same); 20 finish no more. Down-weighting those rows made the tail quadratic but
# failed far from the solution (cube 16 -> 13, mesh 16 -> 13). Marked implied, the
# ellipsoid's bounds no longer bind: Newton steps per plan on the rotated ellipsoid
# 9.6 -> 6.7, the same 15 polishes finished, each within 10 steps; the mesh still needs
# 16 (with 10, 10 of its 26 polishes go to the QPs instead of 6 of 22).
_MAX_NEWTON_STEPS = 16
# Newton steps only for programs whose dense Jacobian has at most this many entries
# (grasps: 1,200-36,000). Beyond, a step costs more than the QP: the robot's can
# (463 x 188) took 0.28 s a step against 2 ms a QP.
NEWTON_MAX_ENTRIES = 60000
# A Newton step that overshoots is retried with at least this damping (a shorter
# step, nearer the gradient's) before the QPs take over. Measured (16 seeds): QPs per
# plan on the rotated nonlinear ellipsoid 3.7 (8.6 without the retry, 2.4 with damping
# 1, which took more QPs on the mesh, the cube and the linearized sphere: 1.3, 1.4, 1.0
# against 1.0, 1.1, 0.6).
_RETRY_DAMPING = 0.1
# A Lorentz cone on its boundary that binds only once violated has the Newton steps zigzag
# across it: measured on the nonlinear cylinder, 6 of 16 polishes stalled so and went to
# the QPs (2.2 QPs per plan). Below this equality violation, a cone the step would
# violate binds too: no QP left there, polish 2.8 -> 1.6 ms per plan. Predicted from
# the start (far from the solution), the mesh's circular-cone polishes succeeded 15
# times in 22 instead of 16 (1.25 SDPs per plan instead of 1.12); from 1e-2, 16.
_CONES_PREDICTED_BELOW = 1e-2
# Columns per block of a 130-row Gram matrix (``_gram``; fewer for more rows):
# 130 x 130 x 24 is a product OpenBLAS runs on one thread (0.12 ms whatever the load).
_GRAM_BLOCK = 24


class Polisher:
    """Gauss-Newton steps with cones on one ``BilinearProgram``, set up once."""

    def __init__(self, program: BilinearProgram):
        # No reference to the program is kept: polisher_for's cache is keyed weakly by it.
        self.num_variables = n = program.num_variables
        by_kind = {kind: [c for c in program.constraints if c.kind == kind] for kind in _KINDS}
        rows, scales = [], []
        self._blocks = []  # (kind, first row, length, matrix size) per cone
        self._tagged_rows = {}
        implied = []  # rows the Newton steps leave free (``_newton_step``)
        for kind in _KINDS:
            for constraint in by_kind[kind]:
                first = len(rows)
                if constraint.implied:
                    implied.extend(range(first, first + len(constraint.rows)))
                if constraint.tag:
                    self._tagged_rows.setdefault(constraint.tag, []).extend(
                        range(first, first + len(constraint.rows)))
                size = constraint.size
                row_scales = (svec_scales(size) if kind == "psd"
                              else [1.0] * len(constraint.rows))
                rows.extend(constraint.rows)
                scales.extend(row_scales)
                self._blocks.append((kind, first, len(constraint.rows), size))
        self.num_rows = m = len(rows)
        self._terms = terms = QuadraticRows(rows, scales)
        self._constants = terms.constants  # the same array: update_constants writes it
        self._lin_r, self._lin_i = terms.linear_rows, terms.linear_columns
        self._lin_v = terms.linear_values
        self._q_r, self._q_i = terms.quadratic_rows, terms.quadratic_i
        self._q_j = terms.quadratic_j
        self._q_v = terms.quadratic_values
        self._num_zero = sum(length for kind, _, length, _ in self._blocks if kind == "zero")
        self._index_cones()
        self._newton_nonnegative = np.setdiff1d(self._nonnegative_rows, implied)
        # Jacobian entries in a fixed order: linear, then d/dx_i, then d/dx_j of products.
        rows = np.concatenate([self._lin_r, self._q_r, self._q_r])
        cols = np.concatenate([self._lin_i, self._q_i, self._q_j])
        keys = cols * m + rows  # CSC order: by column, then by row
        unique, self._slot = np.unique(keys, return_inverse=True)
        self._jac_rows, jac_cols = unique % m, unique // m
        self._jac_cols = jac_cols
        # A = [-J, -[I; 0]] in CSC, built by hand so that explicit zeros stay in the
        # pattern (Clarabel's update() needs the same nonzeros every step).
        k = self._num_zero
        per_column = np.bincount(jac_cols, minlength=n)
        self._indptr = np.concatenate([[0], np.cumsum(per_column),
                                       len(unique) + np.arange(1, k + 1)])
        self._indices = np.concatenate([self._jac_rows, np.arange(k)])
        self.num_jacobian_entries = len(unique)
        self._solver = None

    def update_constants(self, tag: str, constants) -> None:
        """Replace the constant terms of the constraints tagged ``tag`` (same order)."""
        rows = self._tagged_rows[tag]
        constants = np.asarray(constants, dtype=float).ravel()
        if len(constants) != len(rows):
            raise ValueError(f"tag {tag!r} has {len(rows)} rows, got {len(constants)} values")
        self._constants[rows] = constants

    # -- evaluating the program --------------------------------------------------------

    def values(self, x: np.ndarray) -> np.ndarray:
        """Every row of the program at x (PSD rows in scaled svec order)."""
        return self._terms(x)

    def jacobian_entries(self, x: np.ndarray) -> np.ndarray:
        """Nonzeros of d rows / dx in the order of the fixed sparsity pattern."""
        entries = np.concatenate([self._lin_v, self._q_v * x[self._q_j],
                                  self._q_v * x[self._q_i]])
        return np.bincount(self._slot, weights=entries, minlength=self.num_jacobian_entries)

    def _index_cones(self):
        """Row indices by cone, so that ``violation`` needs no loop over constraints."""
        def rows(kind):
            return np.array([r for k, first, length, _ in self._blocks if k == kind
                             for r in range(first, first + length)], dtype=int)
        self._zero_rows, self._nonnegative_rows = rows("zero"), rows("nonnegative")
        self._zero_slice = slice(0, len(self._zero_rows))
        self._nonnegative_slice = slice(len(self._zero_rows),
                                        len(self._zero_rows) + len(self._nonnegative_rows))
        lorentz = [(first, length) for k, first, length, _ in self._blocks if k == "lorentz"]
        self._lorentz_heads = np.array([first for first, _ in lorentz], dtype=int)
        self._lorentz_tails = np.array([r for first, length in lorentz
                                        for r in range(first + 1, first + length)], dtype=int)
        self._lorentz_groups = np.array([g for g, (_, length) in enumerate(lorentz)
                                         for _ in range(length - 1)], dtype=int)
        # Sums tails by cone (tails x cones, 0/1), for all points or rows at once.
        self._lorentz_sum = (self._lorentz_groups[:, None]
                             == np.arange(len(lorentz))[None, :]).astype(float)
        self._psd = [(first, length, size) for k, first, length, size in self._blocks
                     if k == "psd"]
        # Per PSD block, (rows of its matrix's entries, row by row, and their 1/scale):
        # the matrix is values[gather] * unscale, one fancy index.
        self._psd_gathers = [_matrix_gather(first, size) for first, _, size in self._psd]

    def violation(self, x: np.ndarray, values: np.ndarray | None = None) -> float:
        """Largest violation of any row or cone at x; PSD by the smallest eigenvalue.

        ``_violations`` of one point, on 1-D arrays: half its numpy calls (the Newton
        steps take 7 a polish).
        """
        values = self.values(x) if values is None else values
        if not np.isfinite(values.sum()):
            return np.inf  # no solution, and max() would lose a nan
        worst = 0.0
        if len(self._zero_rows):
            worst = max(worst, float(np.abs(values[self._zero_slice]).max()))
        if len(self._nonnegative_rows):
            worst = max(worst, -float(values[self._nonnegative_slice].min()))
        if len(self._lorentz_heads):
            worst = max(worst, float((self._lorentz_lengths(values)
                                      - values[self._lorentz_heads]).max()))
        for (_, _, size), (gather, unscale) in zip(self._psd, self._psd_gathers):
            matrix = (values[gather] * unscale).reshape(size, size)
            if not _positive_definite(matrix):
                worst = max(worst, -float(np.linalg.eigvalsh(matrix)[0]))
        return worst

    def _violations(self, values):
        """``violation`` of each row of values (points by rows), all at once."""
        worst = np.zeros(len(values))
        # Rows come kind by kind (_KINDS): the equalities and inequalities are slices.
        if len(self._zero_rows):
            np.maximum(worst, np.abs(values[:, self._zero_slice]).max(axis=1), out=worst)
        if len(self._nonnegative_rows):
            np.maximum(worst, -values[:, self._nonnegative_slice].min(axis=1), out=worst)
        if len(self._lorentz_heads):
            squares = values[:, self._lorentz_tails] ** 2 @ self._lorentz_sum
            np.maximum(worst, (np.sqrt(squares) - values[:, self._lorentz_heads]).max(axis=1),
                       out=worst)
        for (_, _, size), (gather, unscale) in zip(self._psd, self._psd_gathers):
            matrices = (values[:, gather] * unscale).reshape(len(values), size, size)
            # A positive definite one adds nothing (worst >= 0): Cholesky says so in 0.4 us
            # against eigvalsh's 5 (6 x 6), and most are.
            smallest = [0.0 if _positive_definite(m) else np.linalg.eigvalsh(m)[0]
                        for m in matrices]
            np.maximum(worst, -np.array(smallest), out=worst)
        # maximum() keeps a nan; a point with one is no solution.
        if not np.isfinite(values.sum() + worst.sum()):
            worst[~np.isfinite(values.sum(axis=1)) | np.isnan(worst)] = np.inf
        return worst

    # -- stepping ----------------------------------------------------------------------

    def polish(self, x: np.ndarray, tolerance: float = 1e-7, max_steps: int = 8,
               min_progress: float = 0.7) -> tuple[np.ndarray | None, int]:
        """Return (a point within ``tolerance`` of feasible near ``x``, or None; steps).

        First Newton steps in numpy (``newton``); where they stop short, the QPs
        (``cone_steps``) from ``x`` itself, as if no Newton step had been taken: a
        Newton path that stalls can end where the expanded cones have no solution (the
        robot's can, seed 2), so it hands over nothing but the time it took. The count
        is of both kinds of step.
        """
        x = np.array(x, dtype=float)
        if x.shape != (self.num_variables,):
            raise ValueError(f"x has shape {x.shape}, the program {self.num_variables} "
                             "variables")
        point, newtons = None, 0
        if self.num_rows * self.num_variables <= NEWTON_MAX_ENTRIES:
            point, newtons = self.newton(x, tolerance, min_progress)
        if point is not None:
            return point, newtons
        point, qps = self.cone_steps(x, tolerance, max_steps, min_progress)
        return point, newtons + qps

    def newton(self, x, tolerance=1e-7, min_progress=0.7):
        """Return (a point within ``tolerance`` of feasible, or None; Newton steps).

        Each step is ``_newton_step``'s, taken as far as ``_along`` finds best; one that
        does not cut the violation by ``min_progress`` is retried once with at least
        _RETRY_DAMPING (shorter, nearer the gradient); None after a retry that does not
        either, or _MAX_NEWTON_STEPS steps.
        """
        # The rows' values at x go from each step to the next (``_along`` has them).
        values = self.values(x)
        worst, damping = self.violation(x, values), INITIAL_DAMPING
        for step in range(_MAX_NEWTON_STEPS + 1):
            if worst <= tolerance:
                return x, step
            trial, violation, trial_values = self._along(
                x, self._newton_step(x, damping, values), worst, values)
            if violation > min_progress * worst:
                damping = max(damping, _RETRY_DAMPING)
                trial, violation, trial_values = self._along(
                    x, self._newton_step(x, damping, values), worst, values)
                if violation > min_progress * worst:
                    break
            x, worst, values = trial, violation, trial_values
            damping = max(damping / 10.0, MIN_DAMPING)
        return None, step + 1

    def cone_steps(self, x, tolerance=1e-7, max_steps=8, min_progress=0.7):
        """Return (a point within ``tolerance`` of feasible near ``x``, or None; QP solves).

        Each QP step d (``_step``) is taken as far as x + d, x + d/2, x + d/4 or x + d/8,
        whichever violates least (``_along``). A step that cuts the violation by
        ``min_progress`` is taken and the damping drops tenfold (towards Gauss-Newton,
        quadratic convergence); one that does not is retried with ten times the damping
        (a shorter, steepest-descent-like step), as Levenberg-Marquardt does. None when
        the damping passes MAX_DAMPING, a QP fails (Clarabel does not solve it: the
        expanded cones are infeasible), ``max_steps`` QPs are spent, or progress is too
        slow (``_PROGRESS_MARKS``).
        """
        worst = first = self.violation(x)
        damping = INITIAL_DAMPING
        for step in range(max_steps + 1):
            if worst <= tolerance:
                return x, step
            if step == max_steps or worst > _PROGRESS_MARKS.get(step, np.inf) * first:
                break
            target = self._step(x, worst, damping)
            if target is None:
                break
            trial, violation, _ = self._along(x, target, worst)
            if violation <= min_progress * worst:
                x, worst = trial, violation
                damping = max(damping / 10.0, MIN_DAMPING)
            elif damping < MAX_DAMPING:
                damping *= 10.0
            else:
                break
        return None, step

    def _along(self, x, target, worst, start=None):
        """Return the least violating of x + d, x + d/2, x + d/4, x + d/8 (d = target - x).

        (point, its violation, its rows' values); ``start``: the rows' values at x, if
        known. The full step when it cuts the violation to _FULL_STEP_PROGRESS (the
        quadratic phase), without looking at the others. The rows are quadratic in x, so
        along the step they are v(x) + a (v(x + d) - v(x) - Q(d)) + a^2 Q(d), Q the
        products' part: the shorter steps' rows need no evaluation of their own, and
        their eigenvalues are one batched call.
        """
        full = self.values(target)
        violation = self.violation(target, full)
        if violation <= _FULL_STEP_PROGRESS * worst:
            return target, violation, full
        step = target - x
        start = self.values(x) if start is None else start
        curvature = np.bincount(self._q_r, self._q_v * step[self._q_i] * step[self._q_j],
                                minlength=self.num_rows)
        fractions = np.array(_STEP_FRACTIONS[1:])[:, None]
        shorter = start + fractions * (full - start - curvature) + fractions ** 2 * curvature
        violations = np.concatenate([[violation], self._violations(shorter)])
        best = int(np.argmin(violations))
        if best == 0:
            return target, violation, full
        return x + _STEP_FRACTIONS[best] * step, violations[best], shorter[best - 1]

    def _newton_step(self, x, damping, values=None):
        """Return x + d, d the least-norm step that zeroes the binding rows' linearisation.

        ``values``: the rows' values at x, if known.

        The rows that bind are the equalities and those violated, or that would be
        after the step (inequalities; Lorentz cones once the equalities are within
        _CONES_PREDICTED_BELOW); the step solves them, linearised, as equalities,
        d = -J' (J J' + damping I)^-1 r (Levenberg-Marquardt in its dual form): violated
        rows land on their boundary, satisfied ones stay free.
        A Lorentz cone binds by |y| - t, a PSD matrix by each negative eigenvalue
        (q' M q, q its unit eigenvector).
        """
        values = self.values(x) if values is None else values
        entries = self.jacobian_entries(x)
        jacobian = np.zeros((self.num_rows, self.num_variables))
        jacobian[self._jac_rows, self._jac_cols] = entries
        zero = self._zero_slice
        residuals, gradients = [values[zero]], [jacobian[zero]]
        for (first, length, size), (gather, unscale) in zip(self._psd, self._psd_gathers):
            matrix = (values[gather] * unscale).reshape(size, size)
            if _positive_definite(matrix):
                continue  # no negative eigenvalue to bind
            eigenvalues, vectors = np.linalg.eigh(matrix)
            rows, cols, scales = svec_indices(size)
            for k in np.flatnonzero(eigenvalues < 0):
                q = vectors[:, k]
                residuals.append(eigenvalues[k:k + 1])
                # q' M q = svec(q q') . svec(M)
                gradients.append(_weighted_rows(jacobian[first:first + length],
                                                scales * q[rows] * q[cols]))
        cones = self._lorentz_heads
        lengths = self._lorentz_lengths(values)
        cone_residuals, cone_gradients = self._cone_rows(values, jacobian, lengths)
        cone_binding = cone_residuals > 0
        predict = len(residuals[0]) == 0 or np.abs(residuals[0]).max() < _CONES_PREDICTED_BELOW
        nonnegative = self._newton_nonnegative
        binding = values[nonnegative] < 0
        for _ in range(2):  # rows the step would violate bind too
            rows = nonnegative[binding]
            step = _least_norm(
                np.concatenate(gradients + [cone_gradients[cone_binding], jacobian[rows]]),
                np.concatenate(residuals + [cone_residuals[cone_binding], values[rows]]),
                damping)
            # J d from the nonzeros: a dense product this size would start BLAS threads.
            after = values + np.bincount(self._jac_rows, entries * step[self._jac_cols],
                                         minlength=self.num_rows)
            newly = (after[nonnegative] < 0) & ~binding
            newly_cones = (self._lorentz_lengths(after) - after[cones] > 0) & ~cone_binding \
                & predict
            if not (newly.any() or newly_cones.any()):
                break
            binding |= newly
            cone_binding |= newly_cones
        return x + step

    def _lorentz_lengths(self, values):
        """|y| of every Lorentz cone (t, y) at these row values."""
        return np.sqrt(np.bincount(self._lorentz_groups, weights=values[self._lorentz_tails] ** 2,
                                   minlength=len(self._lorentz_heads)))

    def _cone_rows(self, values, jacobian, lengths):
        """(|y| - t, its gradient) of every Lorentz cone (t, y), linearised at these values."""
        tails = self._lorentz_tails
        # |y| has no gradient at y = 0: there only the head t can move (up).
        safe = np.where(lengths > 0, lengths, np.inf)
        weights = values[tails] / safe[self._lorentz_groups]
        tail_gradients = self._lorentz_sum.T @ (jacobian[tails] * weights[:, None])
        heads = self._lorentz_heads
        return lengths - values[heads], tail_gradients - jacobian[heads]

    def _step(self, x, worst, damping):
        """One Gauss-Newton step: variables (d, e), y = x + d, e the equality errors.

        The objective is divided by worst^2 so that it is O(1) whatever the violation:
        Clarabel's gap tolerances are absolute, and |e|^2 ~ 1e-10 would be lost in them.
        """
        n, k = self.num_variables, self._num_zero
        data = np.concatenate([-self.jacobian_entries(x), -np.ones(k)])
        # Row r of the step is values[r] + J[r] d: A (d, e) + s = b, s in the cone.
        b = self.values(x)
        diagonal = np.concatenate([np.full(n, damping), np.ones(k)]) / max(worst, 1e-12) ** 2
        if self._solver is None:
            self._setup(sp.diags(diagonal, format="csc"), data, b)
        else:
            self._solver.update(P=diagonal, A=data, b=b)  # P's nonzeros: its diagonal
        # Far from feasible a rough step does as well as an exact one (the next violation
        # is ~worst^2 either way); only the last steps need the tight gap.
        self._set_gap(_ROUGH_GAP if worst > _ROUGH_ABOVE else _FINE_GAP)
        result = self._solver.solve()
        if str(result.status) not in ("Solved", "AlmostSolved"):
            return None
        return x + np.array(result.x[:n])

    def _set_gap(self, gap):
        if gap != self._gap:
            settings = self._solver.get_settings()
            settings.tol_gap_abs = settings.tol_gap_rel = self._gap = gap
            # Rough steps need no iterative refinement: measured 15-30% faster per QP and
            # the same steps on the peers problems. Fine ones do (a 1e-9 polish fails
            # without it).
            settings.iterative_refinement_enable = gap == _FINE_GAP
            self._solver.update(settings=settings)

    def _setup(self, P, data, b):
        n, k = self.num_variables, self._num_zero
        A = sp.csc_matrix((data, self._indices, self._indptr), shape=(self.num_rows, n + k))
        cones = [clarabel.ZeroConeT(k)] if k else []
        # The equality rows are the first k rows, one zero cone (above).
        cones += [CLARABEL_CONES[kind](size if kind == "psd" else length)
                  for kind, _, length, size in self._blocks if kind != "zero"]
        settings = fixed_structure_settings()
        settings.input_sparse_dropzeros = False
        settings.max_iter = 50
        settings.tol_gap_abs = settings.tol_gap_rel = self._gap = _FINE_GAP
        # Measured: 30% faster per QP on linearized cones, same steps.
        settings.equilibrate_enable = False
        self._solver_cones = cones
        self._solver = clarabel.DefaultSolver(P, np.zeros(n + k), A, b, cones, settings)


def _matrix_gather(first, size):
    """Return (rows, 1/scales) that read a PSD block's matrix off svec rows at ``first``."""
    rows, cols, scales = svec_indices(size)
    position = np.empty((size, size), dtype=int)
    position[rows, cols] = position[cols, rows] = np.arange(len(rows))
    position = position.ravel()
    return first + position, 1.0 / scales[position]


def _weighted_rows(rows, weights):
    """Return the rows weighted and summed (1, n), without BLAS (a loop in numpy's C)."""
    return np.sum(rows * weights[:, None], axis=0, keepdims=True)


def _least_norm(jacobian, residual, damping):
    """Return d = -J' (J J' + damping I)^-1 r, the Levenberg-Marquardt step (smaller form).

    With more rows than variables, the same d as -(J' J + damping I)^-1 J' r.
    OpenBLAS runs a product of 100+ rows on several threads, which cost 2-8x the CPU
    time of one when the 2 cores are busy (a 130 x 116 Gram matrix: 1.6 vs 0.2 ms under
    a load of 7): the Gram matrix is summed over blocks of _GRAM_BLOCK columns, each
    product too small to be split, and solved by scipy's LU, which stays on one thread
    at these sizes (0.12 ms either way).
    """
    rows, variables = jacobian.shape
    if rows <= variables:
        normal = _gram(jacobian)
        normal.flat[::rows + 1] += damping
        return -np.einsum("ij,i->j", jacobian, _solve(normal, residual))
    normal = _gram(jacobian.T)
    normal.flat[::variables + 1] += damping
    return -_solve(normal, np.einsum("ij,i->j", jacobian, residual))


def _positive_definite(matrix):
    """Say whether a symmetric matrix is positive definite (its Cholesky factor exists)."""
    return lapack.dpotrf(matrix)[1] == 0


def _gram(matrix):
    """Return matrix @ matrix.T, block by block of columns (``_least_norm``)."""
    columns = max(1, _GRAM_BLOCK * 130**2 // len(matrix) ** 2)
    if matrix.shape[1] <= columns:
        return matrix @ matrix.T  # one block (a grasp's few binding rows)
    gram = np.zeros((len(matrix), len(matrix)))
    for first in range(0, matrix.shape[1], columns):
        block = matrix[:, first:first + columns]
        gram += block @ block.T
    return gram


def _solve(matrix, vector):
    """Return matrix^-1 vector, matrix symmetric positive definite (damped Gram matrix).

    While small, LAPACK's Cholesky solve called directly (0.9 us at 20 x 20 against
    numpy's 4 us of call overhead); numpy's LU if that finds the damping too small to
    keep it positive definite; scipy's LU (one thread) above.
    """
    if len(vector) <= 64:
        _, solution, info = lapack.dposv(matrix, vector)
        return solution if info == 0 else np.linalg.solve(matrix, vector)
    return scipy.linalg.lu_solve(scipy.linalg.lu_factor(matrix, check_finite=False), vector,
                                 check_finite=False)


_POLISHERS = weakref.WeakKeyDictionary()


def polisher_for(program: BilinearProgram) -> Polisher:
    """Return the one ``Polisher`` of ``program`` (set up on first use, dropped with it)."""
    if not isinstance(program, BilinearProgram):
        raise TypeError("polisher_for needs a BilinearProgram")
    if program not in _POLISHERS:
        _POLISHERS[program] = Polisher(program)
    return _POLISHERS[program]


def draw_program_points(relaxation, z, count, rng):
    """Yield ``count`` points of the program's variables drawn about a relaxation's point.

    Each block's variables come from N(x_k, X_k - x_k x_k'), its moments in ``z`` (the
    randomisation step of Section 2.3, ``SemidefiniteRelaxation.draw_variables``), the
    others keep z's values: starts for a polish when z's own x is not enough.
    """
    for _ in range(count):
        yield relaxation.draw_variables(z, rng)
