"""The first-order expansion of a bilinear program about a point, inside a trust region.

Every product x_i x_j becomes x0_i x_j + x_i x0_j - x0_i x0_j, so the program turns into
an SDP in the original variables (no lifted blocks, no rank gap): a local model of the
BMI that is exact to first order at x0. Trust regions |x_I - x0_I| <= radius keep a step
where the model is good; the caller decides whether the step pays, as in any trust-region
method.
"""

import numpy as np

from .polynomial import Quadratic, variable
from .program import BilinearProgram, Constraint
from .relaxation import SemidefiniteRelaxation
from ..status import Status


def first_order(expression: Quadratic | float, point: np.ndarray) -> Quadratic | float:
    """Return the expansion of a Quadratic (or number) about ``point``, degree <= 1."""
    if not isinstance(expression, Quadratic) or not expression.quadratic:
        return expression
    constant, linear = expression.constant, dict(expression.linear)
    for (i, j), c in expression.quadratic.items():
        constant -= c * point[i] * point[j]
        linear[i] = linear.get(i, 0.0) + c * point[j]
        linear[j] = linear.get(j, 0.0) + c * point[i]
    return Quadratic(constant, linear)


def linearize(program: BilinearProgram, point: np.ndarray,
              trust_regions: tuple = ()) -> BilinearProgram:
    """Return the program expanded about ``point``, with (indices, radius) trust regions.

    Tags carry over, so tagged constants can still be replaced in the expanded SDP.
    """
    point = np.asarray(point, dtype=float)
    if point.shape != (program.num_variables,):
        raise ValueError(f"point has shape {point.shape}, the program "
                         f"{program.num_variables} variables")
    expanded = BilinearProgram()
    expanded.variable_names = list(program.variable_names)
    expanded.constraints = [
        Constraint(c.kind, tuple(first_order(row, point) for row in c.rows), c.size, c.tag)
        for c in program.constraints]
    expanded.cost = first_order(program.cost, point)
    for indices, radius in trust_regions:
        expanded.add_lorentz_cone_constraint(
            [Quadratic(float(radius))] + [variable(i) - point[i] for i in indices])
    return expanded


def variable_indices(*arrays) -> list[int]:
    """Return the indices of the entries that are bare variables x_i; skip the others."""
    found = (_bare_variable(e) for array in arrays
             for e in np.ravel(np.asarray(array, dtype=object)))
    return [index for index in found if index is not None]


def assign(point: np.ndarray, expressions, values) -> None:
    """Set point[i] = value for each entry of ``expressions`` that is a bare variable x_i."""
    for e, value in zip(np.ravel(np.asarray(expressions, dtype=object)), np.ravel(values)):
        index = _bare_variable(e)
        if index is not None:
            point[index] = value


def _bare_variable(expression):
    if isinstance(expression, Quadratic) and not expression.quadratic \
            and expression.constant == 0.0 and len(expression.linear) == 1:
        (index, coefficient), = expression.linear.items()
        if coefficient == 1.0:
            return index
    return None


def complete(program: BilinearProgram, point: np.ndarray,
             known) -> tuple[np.ndarray, np.ndarray]:
    """Fill in the variables that equality rows determine once ``known`` ones are set.

    Rows that are affine in the still unknown variables (given the known ones) are
    grouped by those unknowns and solved by least squares as soon as a group has as many
    rows as unknowns, until nothing changes: definitions y = f(x) such as a child link's
    quaternion from its parent's, or coordinates that place a point. Returns the point and
    the mask of what is known.
    """
    point = np.array(point, dtype=float)
    mask = np.zeros(program.num_variables, dtype=bool)
    mask[list(known)] = True
    rows = [row for c in program.constraints if c.kind == "zero" for row in c.rows]
    changed = True
    while changed:
        changed = False
        groups = {}
        for row in rows:
            affine = _affine_in_unknowns(row, point, mask)
            if affine is not None and affine[0]:
                groups.setdefault(tuple(sorted(affine[0])), []).append(affine)
        for unknowns, affines in groups.items():
            if len(affines) < len(unknowns) or mask[list(unknowns)].any():
                continue
            matrix = np.array([[coefficients.get(i, 0.0) for i in unknowns]
                               for coefficients, _ in affines])
            offsets = np.array([offset for _, offset in affines])
            solution, *_ = np.linalg.lstsq(matrix, -offsets, rcond=None)
            if np.linalg.matrix_rank(matrix) == len(unknowns):
                point[list(unknowns)] = solution
                mask[list(unknowns)] = True
                changed = True
    return point, mask


def carry_over(program: BilinearProgram, names: list[str], x: np.ndarray) -> np.ndarray:
    """Return ``x`` (values of the variables ``names`` of another program) for ``program``.

    Variables are matched by name; those ``program`` adds are filled in by ``complete``
    where its equality rows determine them, and are 0 otherwise. For warm-starting a
    program that grew from the one ``x`` nearly solved.
    """
    index = {name: k for k, name in enumerate(names)}
    point = np.zeros(program.num_variables)
    known = [k for k, name in enumerate(program.variable_names) if name in index]
    point[known] = [x[index[program.variable_names[k]]] for k in known]
    return complete(program, point, known)[0]


def _affine_in_unknowns(row, point, mask):
    """({unknown: coefficient}, offset) of a row with the known variables substituted."""
    coefficients, offset = {}, row.constant
    for i, c in row.linear.items():
        if mask[i]:
            offset += c * point[i]
        else:
            coefficients[i] = coefficients.get(i, 0.0) + c
    for (i, j), c in row.quadratic.items():
        if mask[i] and mask[j]:
            offset += c * point[i] * point[j]
        elif mask[i] or mask[j]:
            known, unknown = (i, j) if mask[i] else (j, i)
            coefficients[unknown] = coefficients.get(unknown, 0.0) + c * point[known]
        else:
            return None
    return {i: c for i, c in coefficients.items() if c != 0.0}, offset


def residual(program: BilinearProgram, point: np.ndarray) -> float:
    """Largest violation of any equality or inequality row at ``point``."""
    worst = 0.0
    for constraint in program.constraints:
        values = [row.evaluate(point) for row in constraint.rows]
        if constraint.kind == "zero":
            worst = max(worst, max(abs(v) for v in values))
        elif constraint.kind == "nonnegative":
            worst = max(worst, -min(values))
        elif constraint.kind == "lorentz":
            worst = max(worst, float(np.linalg.norm(values[1:]) - values[0]))
        else:
            raise ValueError("residual() knows no PSD rows")
    return worst


def restore(program: BilinearProgram, point: np.ndarray, tolerance: float = 1e-8,
            max_steps: int = 8) -> np.ndarray | None:
    """Return a feasible point near ``point`` by Gauss-Newton steps on the constraints.

    Each step solves min |y - point| over the first-order expansion about the last y (an
    SOCP), which converges quadratically from a point close to the feasible set. Returns
    the point, or None if ``tolerance`` is not reached in ``max_steps``.
    """
    target = np.asarray(point, dtype=float)
    current = target
    for _ in range(max_steps):
        if residual(program, current) <= tolerance:
            return current
        expanded = linearize(program, current)
        (distance,) = expanded.new_variables(1, "restore.distance")
        expanded.add_lorentz_cone_constraint(
            [distance] + [variable(i) - target[i] for i in range(len(target))])
        expanded.set_cost(distance)
        relaxation = SemidefiniteRelaxation(expanded)
        solution = relaxation.minimize_cost()
        if solution.status != Status.FEASIBLE:
            return None
        current = relaxation.variables(solution.z)[:len(target)]
    return current if residual(program, current) <= tolerance else None
