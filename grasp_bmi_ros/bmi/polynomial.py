"""Polynomials of degree at most two in the decision variables of a bilinear program.

A ``Quadratic`` is the entry of a BMI (eq. 2): a constant, a linear part and a part that
is bilinear (i != j) or quadratic (i == j) in the variables. Products that would exceed
degree two raise, so every constraint built from them is a BMI by construction.
"""

import numpy as np


class DegreeError(ValueError):
    """A product of expressions has degree above two: it is not bilinear."""


class Quadratic:
    """``constant + sum_i linear[i] x_i + sum_{i<=j} quadratic[(i, j)] x_i x_j``."""

    __slots__ = ("constant", "linear", "quadratic")
    # numpy must hand ``float * Quadratic`` to our __rmul__, not wrap us in an array.
    __array_ufunc__ = None

    def __init__(self, constant: float = 0.0, linear: dict[int, float] | None = None,
                 quadratic: dict[tuple[int, int], float] | None = None):
        self.constant = float(constant)
        self.linear = linear if linear is not None else {}
        self.quadratic = quadratic if quadratic is not None else {}

    @property
    def degree(self) -> int:
        if self.quadratic:
            return 2
        return 1 if self.linear else 0

    def __add__(self, other):
        if isinstance(other, np.ndarray):
            return _elementwise(other, lambda o: self + o)
        if not isinstance(other, Quadratic):
            return Quadratic(self.constant + other, self.linear.copy(), self.quadratic.copy())
        linear = self.linear.copy()
        for i, c in other.linear.items():
            linear[i] = linear.get(i, 0.0) + c
        quadratic = self.quadratic.copy()
        for ij, c in other.quadratic.items():
            quadratic[ij] = quadratic.get(ij, 0.0) + c
        return Quadratic(self.constant + other.constant, linear, quadratic)

    __radd__ = __add__

    def __neg__(self):
        return self * -1.0

    def __sub__(self, other):
        return self + (-other)

    def __rsub__(self, other):
        return (-self) + other

    def __mul__(self, other):
        if isinstance(other, np.ndarray):
            return _elementwise(other, lambda o: self * o)
        if not isinstance(other, Quadratic):
            k = float(other)
            return Quadratic(
                self.constant * k,
                {i: c * k for i, c in self.linear.items()},
                {ij: c * k for ij, c in self.quadratic.items()},
            )
        if self.degree + other.degree > 2:
            raise DegreeError("product of degree > 2 is not bilinear")
        if self.degree == 0:
            return other * self.constant
        if other.degree == 0:
            return self * other.constant
        linear = {i: c * other.constant for i, c in self.linear.items()}
        for i, c in other.linear.items():
            linear[i] = linear.get(i, 0.0) + c * self.constant
        quadratic = {}
        for i, a in self.linear.items():
            for j, b in other.linear.items():
                key = (i, j) if i <= j else (j, i)
                quadratic[key] = quadratic.get(key, 0.0) + a * b
        return Quadratic(self.constant * other.constant, linear, quadratic)

    __rmul__ = __mul__

    def __truediv__(self, other):
        return self * (1.0 / float(other))

    def __repr__(self):
        return f"Quadratic({self.constant}, {self.linear}, {self.quadratic})"

    def evaluate(self, x: np.ndarray) -> float:
        """Value at the point ``x`` (a 1-D array over all variables)."""
        value = self.constant
        for i, c in self.linear.items():
            value += c * x[i]
        for (i, j), c in self.quadratic.items():
            value += c * x[i] * x[j]
        return value


def _elementwise(array, operation):
    # With __array_ufunc__ = None numpy will not broadcast us, so we broadcast ourselves.
    return np.array([operation(o) for o in array.flat], dtype=object).reshape(array.shape)


def as_quadratic(value: Quadratic | float) -> Quadratic:
    """Wrap a number as a constant polynomial; leave polynomials alone."""
    return value if isinstance(value, Quadratic) else Quadratic(value)


def variable(index: int) -> Quadratic:
    """Return the polynomial ``x_index``."""
    return Quadratic(0.0, {index: 1.0})


def evaluate(expressions, x: np.ndarray) -> np.ndarray:
    """Evaluate an array of polynomials (or numbers) elementwise at ``x``."""
    expressions = np.asarray(expressions, dtype=object)
    flat = [e.evaluate(x) if isinstance(e, Quadratic) else float(e) for e in expressions.flat]
    return np.array(flat, dtype=float).reshape(expressions.shape)


class QuadraticRows:
    """A list of polynomials with their terms gathered once into arrays, evaluated at once.

    ``scales`` multiplies each row (default 1). The arrays are public: a caller builds
    Jacobian patterns from them (``bmi.polish``). Evaluating is two bincounts, where
    ``evaluate`` walks every term in Python.
    """

    def __init__(self, rows, scales=None):
        rows = [as_quadratic(float(r)) if not isinstance(r, Quadratic) else r for r in rows]
        scales = np.ones(len(rows)) if scales is None else np.asarray(scales, dtype=float)
        self.constants = np.array([r.constant for r in rows], dtype=float) * scales
        linear = np.array([(k, i, c * scales[k]) for k, r in enumerate(rows)
                           for i, c in r.linear.items()], dtype=float).reshape(-1, 3)
        quadratic = np.array([(k, i, j, c * scales[k]) for k, r in enumerate(rows)
                              for (i, j), c in r.quadratic.items()],
                             dtype=float).reshape(-1, 4)
        self.linear_rows, self.linear_columns = (linear[:, k].astype(int) for k in range(2))
        self.linear_values = linear[:, 2]
        self.quadratic_rows, self.quadratic_i, self.quadratic_j = (
            quadratic[:, k].astype(int) for k in range(3))
        self.quadratic_values = quadratic[:, 3]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        m = len(self.constants)
        return (self.constants
                + np.bincount(self.linear_rows, self.linear_values * x[self.linear_columns],
                              minlength=m)
                + np.bincount(self.quadratic_rows, self.quadratic_values
                              * x[self.quadratic_i] * x[self.quadratic_j], minlength=m))


def dot(a, b) -> Quadratic:
    """Inner product of two vectors of polynomials or numbers (a Quadratic)."""
    total = Quadratic()
    for ai, bi in zip(a, b):
        total = total + ai * bi
    return total


def cross(a, b) -> np.ndarray:
    """Cross product of two 3-vectors of polynomials or numbers (an object array)."""
    return np.array(
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ],
        dtype=object,
    )
