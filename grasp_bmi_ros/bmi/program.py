"""A bilinear program: variables, BMI constraints whose entries are at most bilinear, a cost.

This is problem (1)-(2) of the paper, written the way Drake's ``MathematicalProgram``
writes it: equalities, inequalities, Lorentz cones and PSD matrices, each entry a
``Quadratic``. The program knows nothing of what its variables mean.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .polynomial import Quadratic, as_quadratic, variable


@dataclass(frozen=True)
class Constraint:
    """``rows`` (flat list of Quadratic) in a cone of the given kind.

    kind: ``zero`` (rows == 0), ``nonnegative`` (rows >= 0), ``lorentz``
    (rows[0] >= |rows[1:]|) or ``psd`` (the symmetric ``size`` x ``size`` matrix whose upper
    triangle, column by column, is ``rows``, is positive semidefinite). A ``tag`` names
    constraints whose constants may be replaced later without rebuilding the SDP (a
    target point that changes from one IK query to the next, say). ``implied`` marks
    inequalities that every point satisfying the other constraints satisfies: they only
    tighten the relaxation, and the polish's Newton steps do not make them bind.
    """

    kind: str
    rows: tuple[Quadratic, ...]
    size: int = 0
    tag: str = ""
    implied: bool = False


class BilinearProgram:
    """Decision variables x, constraints at most bilinear in x, a linear or quadratic cost."""

    def __init__(self):
        self.variable_names = []
        self.constraints = []
        self.cost = Quadratic()

    @property
    def num_variables(self) -> int:
        return len(self.variable_names)

    def new_variables(self, count: int, name: str) -> np.ndarray:
        """``count`` new variables named ``name[k]``, as an object array of Quadratic."""
        start = self.num_variables
        self.variable_names.extend(f"{name}[{k}]" for k in range(count))
        return np.array([variable(start + k) for k in range(count)], dtype=object)

    def add_equality_constraint(self, expressions, tag: str = "") -> None:
        """Each entry == 0."""
        self._add("zero", np.ravel(np.asarray(expressions, dtype=object)), tag=tag)

    def add_inequality_constraint(self, expressions, tag: str = "", implied: bool = False) -> None:
        """Each entry >= 0; ``implied``: the other constraints imply it (``Constraint``)."""
        self._add("nonnegative", np.ravel(np.asarray(expressions, dtype=object)), tag=tag,
                  implied=implied)

    def add_lorentz_cone_constraint(self, expressions) -> None:
        """expressions[0] >= |expressions[1:]| (a second-order cone)."""
        rows = np.ravel(np.asarray(expressions, dtype=object))
        if len(rows) < 2:
            raise ValueError("a Lorentz cone needs at least two entries")
        self._add("lorentz", rows)

    def add_psd_constraint(self, matrix) -> None:
        """Constrain the symmetric matrix to be PSD (an LMI once lifted, eq. 4)."""
        matrix = np.asarray(matrix, dtype=object)
        size = matrix.shape[0]
        if matrix.shape != (size, size):
            raise ValueError("a PSD constraint needs a square matrix")
        upper = [matrix[i, j] for j in range(size) for i in range(j + 1)]
        self._add("psd", upper, size)

    def copy(self) -> BilinearProgram:
        """Return a program with the variables, constraints and cost this one has now."""
        duplicate = BilinearProgram()
        duplicate.variable_names = list(self.variable_names)
        duplicate.constraints = list(self.constraints)
        duplicate.cost = self.cost
        return duplicate

    def set_cost(self, expression: Quadratic | float) -> None:
        """Minimise ``expression`` (linear or quadratic; quadratic terms are lifted)."""
        self.cost = as_quadratic(expression)

    def _add(self, kind, rows, size=0, tag="", implied=False):
        rows = tuple(as_quadratic(r) for r in rows)
        self.constraints.append(Constraint(kind, rows, size, tag, implied))

    def quadratic_monomials(self) -> set[tuple[int, int]]:
        """Every (i, j), i <= j, that some constraint or the cost multiplies."""
        monomials = set(self.cost.quadratic)
        for constraint in self.constraints:
            for row in constraint.rows:
                monomials.update(row.quadratic)
        return monomials
