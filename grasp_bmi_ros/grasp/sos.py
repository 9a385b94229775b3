"""The SOS certificate that the Q1 ball lies in the wrench hull (eq. 23-29), as SDP or BMI rows.

The indeterminates are a halfspace w'a + b >= 0 of wrench space: its direction a (6) and
offset b. For the m = n n_e wrench vertices V_k (eq. 22) the S-procedure (28a)-(28b) asks

    b - r - L1(a, b) (a'Q^-1 a - 1) - sum_k L2_k(a, b) (V_k'a + b)  is SOS,  L2_k SOS,

and every r for which such multipliers exist is a lower bound of Q1.

Degrees. L2_k = [1; a]' H_k [1; a] with H_k >= 0 (degree 2) and L1 of degree 2, so the
SOS polynomial sigma of (28a) has degree 4, sigma = m(a)' S m(a) with S >= 0 over the 28
monomials m(a) of degree <= 2 (eq. 29). Lower degrees fail:
- L2_k constant (mu_k): on the ellipsoid a'Q^-1 a = 1 the L1 term vanishes, the b terms
  force sum_k mu_k = 1, and adding the inequality at a to the one at -a leaves -2r >= 0.
- L1 constant: nothing cancels the cubic terms sum_k L2_k(a, b) (V_k'a + b); their b^3 and
  b a a parts force every H_k to have zero b and a rows, so L2_k is constant again.
- L1 of degree 1 (sigma quadratic) certifies nearly the same r for fixed V (within 0.1% on
  the grasps we tried), but then the cubic terms must cancel exactly: 56 equations which,
  with L2 fixed as in the paper's step 2 of Algorithm 2, pin the vertices where they are
  (its SDPs failed numerically). Degree 2 lets sigma absorb them.
b drops out. At these degrees every certificate has L2_k, sigma and the b part of L1 free
of b, the last even constant: (28a) has no b^4 term, so S has a zero b^2 row and no b^3
term, so sum_k (H_k)_bb = 0 and each H_k has a zero b row; then the b^2 terms leave a zero
b row in S too. What remains of (28a), with L1 = L1_a(a) + l_b b, is two identities,

    (i)  sum_k L2_k(a) + l_b (a'Q^-1 a - 1) = 1                              (b terms)
    (ii) -r - L1_a(a) (a'Q^-1 a - 1) - sum_k L2_k(a) V_k'a = sigma(a)        (the rest)

matched coefficient by coefficient over the monomials of a of degree <= 2 and <= 4.

``add_certificate`` writes these rows into a ``BilinearProgram``: with fixed V they form
the SDP of Algorithm 2, step 1 (``certified_radius``); with V = [e; x x e] the BMI of
Algorithm 3, which step 2 of our Algorithm 2 linearises (planner/search.py).
``grasp_program`` builds the grasp geometry of Section 3.1 that goes under them.
"""

import time
from dataclasses import dataclass

import numpy as np

from ..bmi import BilinearProgram, Quadratic, SemidefiniteRelaxation, cross, evaluate
from ..errors import InputError
from .contact_regions import add_contact_region
from .friction import add_rotated_edges
from ..status import Status

WRENCH_DIMENSION = 6
# Monomials of a as sorted index tuples: [1, a_1, ..., a_6] is the Gram basis of L2_k,
# and with every a_i a_j (i <= j) appended, the Gram basis of sigma and the terms of L1_a.
LINEAR_BASIS = ((),) + tuple((j,) for j in range(WRENCH_DIMENSION))
QUADRATIC_BASIS = LINEAR_BASIS + tuple((i, j) for i in range(WRENCH_DIMENSION)
                                       for j in range(i, WRENCH_DIMENSION))
# The constant coefficient of (ii) carries this tag: its constant is -r, which Algorithm 3
# changes in place.
RADIUS_TAG = "sos.radius"


@dataclass
class Certificate:
    """Multipliers of (28a)-(28b) in the reduced form (i)-(ii): variables or numbers."""

    radius: object  # r
    multipliers: np.ndarray  # H_k, (m, 7, 7): L2_k = [1; a]' H_k [1; a]
    lagrange: np.ndarray  # L1_a's coefficients over QUADRATIC_BASIS (28), then l_b
    gram: np.ndarray  # S, (28, 28): sigma = m(a)' S m(a) over QUADRATIC_BASIS
    vertex_variables: object = None  # V_k as variables (m, 6), when V and H_k are both free
    # The program's variables before this index are the caller's (a grasp's, a robot's).
    first_variable: int = 0


@dataclass
class SosBound:
    """Algorithm 2, step 1: the certified radius and the multipliers that certify it."""

    radius: float  # None unless the SDP was solved
    multipliers: np.ndarray  # H_k at the optimum, (m, 7, 7)
    solver_status: str
    seconds: float


def _monomial(*factors):
    return tuple(sorted(sum(factors, ())))


def _combine(terms):
    """Sum c * e over (c, e) pairs in one pass (each Quadratic + would copy its dicts)."""
    constant, linear, quadratic = 0.0, {}, {}
    for c, e in terms:
        if not isinstance(e, Quadratic):
            constant += c * e
            continue
        constant += c * e.constant
        for i, v in e.linear.items():
            linear[i] = linear.get(i, 0.0) + c * v
        for ij, v in e.quadratic.items():
            quadratic[ij] = quadratic.get(ij, 0.0) + c * v
    return Quadratic(constant, linear, quadratic)


class _Coefficients:
    """A polynomial in a whose coefficients are sums of (factor, expression) terms."""

    def __init__(self):
        self.terms = {}

    def add(self, monomial, factor, expression):
        self.terms.setdefault(monomial, []).append((factor, expression))

    def add_gram(self, gram, basis, factor=1.0):
        """Add factor * m' G m over ``basis`` m."""
        for p in range(len(basis)):
            for q in range(p, len(basis)):
                self.add(_monomial(basis[p], basis[q]), factor * (1 + (p != q)), gram[p, q])

    def add_weighted_support(self, gram, vertex_of_entry):
        """Add -L2(a) V'a, L2 = [1; a]' H [1; a], with H_pq times vertex_of_entry[p][q]."""
        for p in range(len(LINEAR_BASIS)):
            for q in range(p, len(LINEAR_BASIS)):
                for j, value in enumerate(vertex_of_entry[p][q]):
                    monomial = _monomial(LINEAR_BASIS[p], LINEAR_BASIS[q], (j,))
                    factor = -(1 + (p != q))
                    if isinstance(value, Quadratic):
                        self.add(monomial, factor, gram[p, q] * value)
                    else:
                        self.add(monomial, factor * value, gram[p, q])

    def add_times_ellipsoid(self, expression, weight_inverse, factor=1.0, times=()):
        """Add factor * expression * (monomial ``times``) * (a'Q^-1 a - 1)."""
        for i in range(WRENCH_DIMENSION):
            for j in range(WRENCH_DIMENSION):
                if weight_inverse[i, j] != 0.0:
                    self.add(_monomial(times, (i, j)), factor * weight_inverse[i, j],
                             expression)
        self.add(times, -factor, expression)

    def rows(self):
        """Each monomial's coefficient, one Quadratic per monomial."""
        return {monomial: _combine(terms) for monomial, terms in self.terms.items()}


def _symmetric_variables(program, size, name):
    """Return a symmetric object matrix whose upper triangle is new variables."""
    upper = iter(program.new_variables(size * (size + 1) // 2, name))
    matrix = np.empty((size, size), dtype=object)
    for p in range(size):
        for q in range(p, size):
            matrix[p, q] = matrix[q, p] = next(upper)
    return matrix


def _second_moments(v):
    return [v[a] * v[b] for a in range(len(v)) for b in range(a, len(v))]


def _row_copies(program, vertex, name):
    """Copy the vertex once per row of H_k, with first and second moments tied.

    The products H_kpq V_k would put all of H_k and V_k in one 35 x 35 moment block, but
    only its entries (1, V) x (1, V, H) and its diagonal are ever used: a chordal pattern
    whose cliques {1, V, row p of H} meet only in {1, V}. By Grone's completion theorem
    blocks (1, C_kp, H_kp.), with copies C tied to one hub V_k by C = s V and
    C C' = s^2 V V', relax exactly as the 35 x 35 block does, and Clarabel solves them
    several times faster (untied copies relax too loosely for Algorithm 1 to converge).
    s = 1/sqrt(7) makes the copies' traces add up to one V's, so that the trace heuristic
    weighs V as the full block would. Returns the (7, 7) grid of C / s = V, by entry,
    and the hub.
    """
    size = len(LINEAR_BASIS)
    scale = 1.0 / np.sqrt(size)
    hub = program.new_variables(WRENCH_DIMENSION, f"{name}.hub")
    program.add_equality_constraint(hub - vertex)
    copies = np.empty((size, size), dtype=object)
    hub_moments = _second_moments(hub)
    for p in range(size):
        copy = program.new_variables(WRENCH_DIMENSION, f"{name}.copy{p}")
        program.add_equality_constraint(copy - scale * hub)
        program.add_equality_constraint([c - scale**2 * h for c, h in
                                         zip(_second_moments(copy), hub_moments)])
        for q in range(p, size):
            copies[p, q] = copies[q, p] = copy / scale
    return copies, hub


def _vertex_variable(program, vertex, name):
    """V_k as variables (so that H_k V_k stays bilinear), every entry of H_k sharing it."""
    hub = program.new_variables(WRENCH_DIMENSION, f"{name}.hub")
    program.add_equality_constraint(hub - vertex)
    return [[hub] * len(LINEAR_BASIS)] * len(LINEAR_BASIS), hub


def add_certificate(program, vertices, weight_inverse, radius=None, for_relaxation=True):
    """Rows (i)-(ii) of (28a)-(28b) for ``vertices`` (m, 6) of numbers or polynomials.

    ``radius``: None for a new variable r, or a number (rows tagged RADIUS_TAG, so that
    ``set_radius`` can change it without a rebuild). The multipliers are new Gram
    matrices H_k >= 0 (28b).

    Polynomial vertices make the BMI of Algorithm 3, H_k times V_k; each entry of H_k
    then multiplies its own copy of V_k (see ``_row_copies``) if ``for_relaxation``; a
    program that is only ever linearised (``bmi.linearize``) needs one variable V_k.
    """
    first_variable = program.num_variables
    vertices = np.asarray(vertices, dtype=object)
    size = len(LINEAR_BASIS)
    vertex_entries = [[[vertex] * size] * size for vertex in vertices]
    hubs = None
    multipliers = np.array([_symmetric_variables(program, size, f"sos.H{k}")
                            for k in range(len(vertices))])
    for gram in multipliers:
        program.add_psd_constraint(gram)  # (28b)
    if any(isinstance(value, Quadratic) for value in vertices.flat):
        lift = _row_copies if for_relaxation else _vertex_variable
        vertex_entries, hubs = zip(*[lift(program, vertex, f"sos.V{k}")
                                     for k, vertex in enumerate(vertices)])
        hubs = np.array(hubs)
    lagrange = program.new_variables(len(QUADRATIC_BASIS) + 1, "sos.l")
    gram = _symmetric_variables(program, len(QUADRATIC_BASIS), "sos.S")
    program.add_psd_constraint(gram)  # sigma is SOS, eq. 29
    tagged = radius is not None
    radius = program.new_variables(1, "sos.r")[0] if radius is None else float(radius)

    balance = _Coefficients()  # (i)
    for h in multipliers:
        balance.add_gram(h, LINEAR_BASIS)
    balance.add_times_ellipsoid(lagrange[-1], weight_inverse)
    balance.add((), -1.0, 1.0)
    program.add_equality_constraint(list(balance.rows().values()))

    identity = _Coefficients()  # (ii), moved to one side: (ii) - sigma = 0
    identity.add((), -1.0, radius)
    for coefficient, monomial in zip(lagrange, QUADRATIC_BASIS):
        identity.add_times_ellipsoid(coefficient, weight_inverse, -1.0, monomial)
    for h, entries in zip(multipliers, vertex_entries):
        identity.add_weighted_support(h, entries)
    identity.add_gram(gram, QUADRATIC_BASIS, -1.0)
    rows = identity.rows()
    # Only the constant coefficient holds r: tagged alone, its constant -r can be replaced.
    program.add_equality_constraint([rows.pop(())], tag=RADIUS_TAG if tagged else "")
    program.add_equality_constraint(list(rows.values()))
    return Certificate(radius, multipliers, lagrange, gram, hubs, first_variable)


def set_radius(relaxation, radius):
    """Change the fixed r of a built ``add_certificate(radius=...)`` (Algorithm 3, step 2)."""
    relaxation.update_constants(RADIUS_TAG, [-float(radius)])


def _weight_inverse(weight_inverse):
    if weight_inverse is None:
        return np.eye(WRENCH_DIMENSION)
    matrix = np.asarray(weight_inverse, dtype=float)
    if matrix.shape != (WRENCH_DIMENSION,) * 2 or not np.all(np.isfinite(matrix)):
        raise InputError("wrench_weights", "the inverse weight must be a finite 6x6 matrix")
    if not np.allclose(matrix, matrix.T) or np.linalg.eigvalsh(matrix)[0] <= 0:
        raise InputError("wrench_weights", "must be symmetric positive definite")
    return (matrix + matrix.T) / 2


def _vertex_array(vertices):
    vertices = np.asarray(vertices, dtype=float)
    if vertices.ndim != 2 or vertices.shape[1] != WRENCH_DIMENSION or len(vertices) == 0 \
            or not np.all(np.isfinite(vertices)):
        raise InputError("vertices", f"must be a finite (m, 6) array, got shape {vertices.shape}")
    return vertices


def _solve(program, certificate, start):
    relaxation = SemidefiniteRelaxation(program)
    solution = relaxation.minimize_cost()
    seconds = time.perf_counter() - start
    if solution.status != Status.FEASIBLE:
        return SosBound(None, None, solution.solver_status, seconds)
    x = relaxation.variables(solution.z)
    return SosBound(float(evaluate([certificate.radius], x)[0]),
                    evaluate(certificate.multipliers, x), solution.solver_status, seconds)


def certified_radius(vertices, weight_inverse=None):
    """Algorithm 2, step 1: maximise r subject to (28a)-(28b) with the vertices fixed.

    ``vertices`` (m, 6) are the wrench vertices V_k of eq. 22, ``weight_inverse`` is
    Q_w^-1 (identity by default). The SDP is always feasible (r very negative is
    certified by constant multipliers), and its r is positive only for force closure.
    """
    start = time.perf_counter()
    program = BilinearProgram()
    certificate = add_certificate(program, _vertex_array(vertices),
                                  _weight_inverse(weight_inverse))
    program.set_cost(-certificate.radius)
    return _solve(program, certificate, start)


def certifies(vertices, radius, weight_inverse=None):
    """Say whether (28a)-(28b) hold for fixed vertices and r: the SDP's status.

    "feasible" (a certificate exists: Q1 >= r), "infeasible" (Clarabel's Farkas
    certificate, checked) or "failed"; close to the largest r, interior-point solvers
    often fail to decide, and ``certified_radius(vertices).radius >= r`` is the sturdier
    test.
    """
    program = BilinearProgram()
    add_certificate(program, _vertex_array(vertices), _weight_inverse(weight_inverse),
                    radius=radius)
    relaxation = SemidefiniteRelaxation(program)
    return relaxation.solve(np.zeros(relaxation.num_lifted)).status


@dataclass
class GraspGeometry:
    """Contacts and their linearized cones as BMI variables, without forces."""

    points: np.ndarray  # x_i, (n, 3)
    axes: np.ndarray  # c_i, (n, 3)
    quaternions: np.ndarray  # z_i, (n, 4)
    edges: np.ndarray  # e_i^j, (n, n_e, 3)

    def vertices(self):
        """V_i^j = [e_i^j; x_i x e_i^j] of eq. 22, (n n_e, 6), bilinear in x and e."""
        return np.array([np.concatenate([e, cross(x, e)])
                         for x, edges in zip(self.points, self.edges) for e in edges])


def grasp_program(shape, contacts, mu, n_edges):
    """Return (program, geometry): a new program with the grasp of Section 3.1.

    The caller adds its own constraints on the contacts (a robot's kinematics, eq. 18-21)
    and then the certificate: ``add_certificate(program, geometry.vertices(), ...)``.
    """
    program = BilinearProgram()
    return program, add_grasp_geometry(program, shape, contacts, mu, n_edges)


def add_grasp_geometry(program, shape, contacts, mu, n_edges, region=None):
    """x_i in S_i with outward normal c_i (eq. 8d, 15-17), edges R(z_i) e_0^j (12a-13).

    No forces: a certified r > 0 puts a ball about the origin inside the wrench hull,
    which is force closure by itself. ``region(program, i, x)``, if given, poses contact
    i's own S_i on x instead and returns its c_i (``facet_pins``: one facet each).
    """
    points, axes, quaternions, edges = [], [], [], []
    for i in range(contacts):
        x = program.new_variables(3, f"x{i}")
        axis = add_contact_region(program, shape, x, f"contact{i}") if region is None \
            else region(program, i, x)
        z = program.new_variables(4, f"cone{i}.z")
        edges.append(add_rotated_edges(program, z, axis, mu, n_edges, f"cone{i}"))
        points.append(x)
        axes.append(axis)
        quaternions.append(z)
    return GraspGeometry(np.array(points), np.array(axes, dtype=object), np.array(quaternions),
                         np.array(edges))
