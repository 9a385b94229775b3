"""Force closure as a BMI (eq. 8a-8d) over contact points, forces and friction cones.

Soft-finger contacts add a torque tau_i c_i about each contact normal, bounded by
|tau_i| <= gamma f_i . c_i (gamma in metres: N m of torsion per N of normal force). Each
contact wrench is then [f_i; x_i x f_i + tau_i c_i], so G gains a column [0; c_i] per
contact (eq. 8a) and the torque balance of eq. 8b gains tau_i c_i.

Also what theory proves before any SDP: ``proved_infeasible``.
"""

import dataclasses
from dataclasses import dataclass
import weakref

import numpy as np

from ..bmi import BilinearProgram, cross, dot
from ..bmi.polynomial import QuadraticRows
from ..bmi.linearization import variable_indices
from .contact_regions import add_contact_direction, add_contact_region, contact_point
from .friction import INTERIOR_MARGIN, add_linearized_cone, add_nonlinear_cone
from .geometry import Cylinder, Ellipsoid, Sphere
from .quality import canonical_cone_edges, cross_rows

# wrench_scale: directions sampled on the region, and how far out (in sizes) the points
# projected onto it start, so that they land on its extremes.
REGION_SAMPLES = 512
FAR = 10.0
# The cone of ``add_grasp_variables`` for proofs about linearized cones: the circular
# cone of mu itself, without INTERIOR_MARGIN. It contains every pyramid inscribed in it
# (canonical_cone_edges puts the edges on its boundary), whatever the pyramid's yaw.
CIRCUMSCRIBING = "circumscribing"


@dataclass
class GraspVariables:
    """The decision variables (or expressions) of one grasp, per contact."""

    points: np.ndarray  # x_i, (n, 3)
    forces: np.ndarray  # f_i, (n, 3)
    axes: np.ndarray  # c_i, (n, 3)
    cones: list  # LinearizedCone per contact, or empty for nonlinear cones
    scale: object = None  # the WrenchScale D of eq. 8a, once force closure is added
    torsions: np.ndarray = None  # tau_i, (n,), soft-finger contacts only


def skew(v):
    """[v]x of eq. 9, for numbers or polynomials."""
    zero = 0.0 * v[0]
    return np.array([[zero, -v[2], v[1]], [v[2], zero, -v[0]], [-v[1], v[0], zero]],
                    dtype=object)


def gram_of_grasp_map(points, soft_axes=None):
    """G G' of eq. 9 in closed form: [[n I, -S], [S, sum |x|^2 I - x x']], S = sum [x]x.

    With ``soft_axes`` (soft-finger contacts) G has a column [0; c_i] per contact, which
    adds sum c_i c_i' to the torque block.
    """
    n = len(points)
    S = sum(skew(x) for x in points)
    lower_right = sum(dot(x, x) * np.eye(3) - np.outer(x, x) for x in points)
    if soft_axes is not None:
        lower_right = lower_right + sum(np.outer(c, c) for c in soft_axes)
    top = np.hstack([n * np.eye(3), -S])
    return np.vstack([top, np.hstack([S, lower_right])]).astype(object)


def add_grasp_variables(program, shape, num_contacts, mu, cone, n_edges,
                        torsional_friction=0.0, unit_normals=False):
    """x_i on S_i, f_i in FC_i: eq. 8c-8d and 10-17, for every contact.

    ``points`` are variables, or linear in variables (``contact_point``). ``cone``:
    "nonlinear", "linearized" or CIRCUMSCRIBING.
    ``torsional_friction`` > 0 (gamma, in the units of ``shape``) makes the contacts soft
    fingers, each with a torsion tau_i in |tau_i| <= gamma f_i . c_i.
    The axes c_i are unit normals, except on circular cones of point contacts without
    ``unit_normals`` (which finger faces need): there they may be any positive multiple
    of the normal (``add_contact_direction``), which saves an ellipsoid 3 variables per
    contact. Pyramids need unit axes (eq. 12b), torsions too (their bound is in f . c).
    """
    points = np.array([contact_point(program, shape, f"x{i}") for i in range(num_contacts)])
    forces = np.array([program.new_variables(3, f"f{i}") for i in range(num_contacts)])
    axes, cones, normal_forces = [], [], []
    circular = cone in ("nonlinear", CIRCUMSCRIBING)
    directions = circular and torsional_friction <= 0 and not unit_normals
    for i in range(num_contacts):
        if directions:
            axis, floor = add_contact_direction(program, shape, points[i], f"contact{i}")
        else:
            axis, floor = add_contact_region(program, shape, points[i], f"contact{i}"), None
        axes.append(axis)
        if circular:
            add_nonlinear_cone(program, forces[i], axis, mu,
                               INTERIOR_MARGIN if cone == "nonlinear" else 0.0, floor)
            normal_forces.append(dot(forces[i], axis))
        else:
            cones.append(add_linearized_cone(program, forces[i], axis, mu, n_edges,
                                             f"cone{i}"))
            # e^j . c = 1 / sqrt(1 + mu^2) for every edge: f . c is linear in w.
            normal_forces.append(cones[-1].weights.sum() / np.sqrt(1.0 + mu * mu))
    torsions = None
    if torsional_friction > 0:
        torsions = program.new_variables(num_contacts, "tau")
        # Shrunk like the friction cones, so the torsion is strictly inside its bound.
        gamma = torsional_friction * (1.0 - INTERIOR_MARGIN)
        program.add_inequality_constraint([gamma * fn - tau
                                           for fn, tau in zip(normal_forces, torsions)])
        program.add_inequality_constraint([gamma * fn + tau
                                           for fn, tau in zip(normal_forces, torsions)])
    return GraspVariables(points, forces, np.array(axes, dtype=object), cones,
                          torsions=torsions)


@dataclass(frozen=True)
class WrenchScale:
    """D = blockdiag(I, J) of eq. 8a as posed here: G G' >= eps D.

    ``axes`` holds J's principal axes as columns and ``reach`` its principal values.
    """

    matrix: np.ndarray
    axes: np.ndarray
    reach: np.ndarray


def wrench_scale(shape, samples=REGION_SAMPLES):
    """D of eq. 8a for contacts on ``shape``'s region, torques about its centre.

    Why D and not the paper's I. G G' = sum_i [[I, -[x_i]x], [[x_i]x, |x_i|^2 I - x_i x_i']],
    and for a unit a, a'(|x|^2 I - x x')a = dist(x, axis a)^2 (axes through the centre).
    On the admissible region that is at most J_a, the largest squared distance of the
    region from the axis. So along forces and along J's principal axes (J = axes
    diag(reach) axes'), each contact adds at most the diagonal of D to G G': D is the most
    one contact can do, and G G' >= eps D asks every principal wrench direction for eps
    contacts' worth of it. That is the same demand on a pencil as on a ball, and does not
    change with the object's size; on a unit sphere J = I and it is the paper's eq. 8a.
    With I instead, a pencil of radius r (r ~ 0.04 on the unit-size pencil) would need
    n r^2 >= eps about its axis, which 4 contacts never reach at eps = 0.01: a false
    proof that it cannot be grasped. The principal axes come from the region's second
    moments; the distances from ``shape.project`` of far points in ``samples`` fixed
    pseudo-random directions, so any shape with ``project`` works. Sampled, J can only
    fall short of the region's true reach, never exceed it.
    """
    # Every sign flip of each direction: on a shape symmetric about its local planes the
    # second moments are then diagonal (round-off is cleared), and J's axes the local
    # ones. The directions of the cube's corners, edges and faces among them reach the
    # extremes of spheres, ellipsoids and cylinders exactly: D = I on a sphere.
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    base = np.vstack([np.eye(3), 1 - np.eye(3), np.ones(3),
                      np.random.default_rng(0).standard_normal((samples // len(signs), 3))])
    directions = (base[:, None, :] * signs).reshape(-1, 3)
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    center = np.asarray(shape.center, dtype=float)
    points, _ = shape.project(center + FAR * shape.size * directions)
    arms = points - center
    moments = arms.T @ arms
    moments[np.abs(moments) < 1e-12 * np.abs(moments).max()] = 0.0
    _, axes = np.linalg.eigh(moments)
    along = arms @ axes
    squared = np.sum(arms * arms, axis=1)[:, None]
    reach = np.max(squared - along**2, axis=0)
    torque = axes @ np.diag(reach) @ axes.T
    matrix = np.block([[np.eye(3), np.zeros((3, 3))], [np.zeros((3, 3)), torque]])
    return WrenchScale(matrix, axes, reach)


def add_force_closure(program, grasp, epsilon, scale):
    """Eq. 8a (G G' >= eps D, D from ``wrench_scale``) and eq. 8b (G f = 0).

    Soft contacts' torsion columns only add to G G', so D (the most one point contact
    gives) still asks the same of every wrench direction.
    """
    soft = grasp.torsions is not None
    gram = gram_of_grasp_map(grasp.points, grasp.axes if soft else None)
    program.add_psd_constraint(gram - epsilon * scale.matrix)  # eq. 8a
    program.add_equality_constraint(grasp.forces.sum(axis=0))  # eq. 8b, forces
    torques = [cross(x, f) for x, f in zip(grasp.points, grasp.forces)]
    if soft:
        torques += [tau * np.asarray(c, dtype=object)
                    for tau, c in zip(grasp.torsions, grasp.axes)]
    program.add_equality_constraint(sum(torques))  # eq. 8b, torques


def force_closure_program(shape, num_contacts, mu, cone, n_edges, epsilon,
                          torsional_friction=0.0, unit_normals=False):
    """Build the BMI of Section 3.1 on ``shape`` (local frame): (program, variables).

    Torques are about ``shape.center``; ``grasp.scale`` is the D of eq. 8a.
    ``unit_normals``: see ``add_grasp_variables``.
    """
    program = BilinearProgram()
    grasp = add_grasp_variables(program, shape, num_contacts, mu, cone, n_edges,
                                torsional_friction, unit_normals)
    grasp.scale = wrench_scale(shape)
    arms = grasp.points - np.asarray(shape.center, dtype=float)
    add_force_closure(program, dataclasses.replace(grasp, points=arms), epsilon, grasp.scale)
    return program, grasp


def pyramid_point(pyramid_program, pyramid, circular_program, circular, x, mu):
    """Return a point of the linearized-cone program made of one ``x`` of the circular one.

    Both programs come from ``force_closure_program`` on the same shape and options, the
    one with ``cone="linearized"`` (``pyramid``), the other ``"nonlinear"``
    (``circular``). Why the point solves the linearized program (eq. 12-14) whenever x
    solves the circular one (eq. 11a): the contacts, normals, forces and torsions are x's,
    so eq. 8a-8d hold as they did. The yaw of each pyramid is free (eq. 12b fixes only
    its axis), and it is turned so that edge e^0 leans the way the tangential force g_t t
    does: R = [t, c x t, c]. With e^j = (c + mu u_j) / s, s = sqrt(1 + mu^2), and
    sum_j e^j = n c / s (the u_j of a regular n-gon sum to 0), the weights
    w_0 = a + b, w_j = b (j > 0), a = s g_t / mu, b = s (g_n - g_t / mu) / n give
    sum_j w_j e^j = g_n c + g_t t = f exactly. The shrunk circular cone has
    g_t <= (1 - INTERIOR_MARGIN) mu g_n and g_n >= 1, so b >= s INTERIOR_MARGIN / n, above
    the w_min = INTERIOR_MARGIN / n of eq. 14, and sum_j w_j / s = g_n >= 1. Where the
    circular program asks less than g_n >= 1 (an ellipsoid's floor, ``friction``), all
    forces and torsions are scaled by one factor up to min g_n = 1 first: eq. 8b is
    homogeneous in them.
    """
    pairing = _pairing(pyramid_program, pyramid, circular_program, circular)
    x = np.asarray(x, dtype=float)
    point = np.zeros(pyramid_program.num_variables)
    point[pairing.shared_to] = x[pairing.shared_from]
    forces, axes = pairing.forces(x), pairing.axes(x)
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    # Normals that are variables of the pyramids' program only (an ellipsoid's: the
    # circular one has just their direction).
    pairing.axis_slots.assign(point, axes)
    normal_forces = np.sum(forces * axes, axis=1)
    least = normal_forces.min()
    # Not for a zero or negative least normal force: no common factor lifts it to 1 (the
    # grasp then fails verification as it stands).
    scale = 1.0 / least if 0.0 < least < 1.0 else 1.0
    if scale != 1.0:
        forces, normal_forces = scale * forces, scale * normal_forces
        pairing.force_slots.assign(point, forces)
        if pairing.torsions is not None:
            pairing.torsion_slots.assign(point, scale * pairing.torsions(x))
    tangential = forces - normal_forces[:, None] * axes
    g_t = np.linalg.norm(tangential, axis=1)
    # No tangential force: every yaw is as good, any unit t normal to c will do.
    any_normal = cross_rows(axes, np.eye(3)[np.argmin(np.abs(axes), axis=1)])
    t = np.where((g_t > 1e-12)[:, None], tangential / np.maximum(g_t, 1e-300)[:, None],
                 any_normal)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    frames = np.empty((len(t), 3, 3))  # columns t, c x t, c
    frames[:, :, 0], frames[:, :, 1], frames[:, :, 2] = t, cross_rows(axes, t), axes
    n_edges = pairing.num_edges
    s = np.sqrt(1.0 + mu * mu)
    weights = np.repeat(s * (normal_forces - g_t / mu)[:, None] / n_edges, n_edges, axis=1)
    weights[:, 0] += s * g_t / mu
    # The edges R(q) e_0^j (eq. 12b): R(q) is the frame itself, to rounding.
    edges = np.einsum("kj,nij->nki", pairing.base_edges(mu), frames)
    point[pairing.cone_columns] = np.hstack([_quaternions_of(frames), weights,
                                             edges.reshape(len(edges), -1)])
    return point


class _Slots:
    """The entries of an array of expressions that are bare variables, and which."""

    def __init__(self, expressions):
        flat = np.ravel(np.asarray(expressions, dtype=object))
        found = [(k, index) for k, e in enumerate(flat) for index in variable_indices(e)]
        self.positions = np.array([k for k, _ in found], dtype=int)
        self.indices = np.array([index for _, index in found], dtype=int)

    def assign(self, point, values):
        """point[i] = value of each entry that is the bare variable x_i (``assign``)."""
        point[self.indices] = np.ravel(values)[self.positions]


class _Evaluator:
    """``evaluate`` of one array of polynomials, its terms gathered once (``QuadraticRows``)."""

    def __init__(self, expressions):
        expressions = np.asarray(expressions, dtype=object)
        self.shape = expressions.shape
        self.rows = QuadraticRows(list(expressions.flat))

    def __call__(self, x):
        return self.rows(x).reshape(self.shape)


@dataclass
class _Pairing:
    """What ``pyramid_point`` needs of a pair of programs that depends on them alone."""

    circular_program: object  # a weak reference: the pairing is dropped with either
    shared_to: np.ndarray  # variables of the pyramids' program ...
    shared_from: np.ndarray  # ... that are these of the circular one (by name)
    forces: _Evaluator
    axes: _Evaluator
    torsions: _Evaluator | None
    axis_slots: _Slots
    force_slots: _Slots
    torsion_slots: _Slots | None
    num_edges: int
    cone_columns: np.ndarray  # per contact: the columns of (z, w^j, e^j) in the point
    _base: tuple = (None, None)  # (mu, canonical_cone_edges of it), the last asked for

    def base_edges(self, mu):
        """Return ``canonical_cone_edges(mu, num_edges)``, computed once per mu."""
        if self._base[0] != mu:
            self._base = (mu, canonical_cone_edges(mu, self.num_edges))
        return self._base[1]


_PAIRINGS = weakref.WeakKeyDictionary()


def _pairing(pyramid_program, pyramid, circular_program, circular):
    """Return the ``_Pairing`` of two programs, found on the first call with them.

    Measured: the name maps and per-cone index lookups were 0.4 ms of a linearized plan's
    4.5 (every plan maps one circular solution), the same every time.
    """
    known = _PAIRINGS.get(pyramid_program)
    if known is not None and known.circular_program() is circular_program:
        return known
    index = {name: k for k, name in enumerate(circular_program.variable_names)}
    shared = np.array([(k, index[name]) for k, name in enumerate(pyramid_program.variable_names)
                       if name in index], dtype=int).reshape(-1, 2)
    num_edges = len(pyramid.cones[0].weights)
    cone_columns = np.array([variable_indices(cone.quaternion, cone.weights, cone.edges)
                             for cone in pyramid.cones], dtype=int)
    # Every entry of a cone is a variable of its own (add_linearized_cone).
    assert cone_columns.shape == (len(pyramid.cones), 4 + 4 * num_edges)
    torsions = circular.torsions is not None and pyramid.torsions is not None
    pairing = _Pairing(weakref.ref(circular_program), shared[:, 0], shared[:, 1],
                       _Evaluator(circular.forces), _Evaluator(circular.axes),
                       _Evaluator(circular.torsions) if torsions else None,
                       _Slots(pyramid.axes), _Slots(pyramid.forces),
                       _Slots(pyramid.torsions) if torsions else None,
                       num_edges, cone_columns)
    _PAIRINGS[pyramid_program] = pairing
    return pairing


def _quaternions_of(rotations):
    """Return unit quaternions (w, x, y, z), w >= 0, of rotation matrices (n, 3, 3).

    Shepperd's method: row k of 4 q q' is 4 q_k q, linear in R; the row of the largest
    diagonal entry, normalised, divides by no small number. On Python floats: for 3-4
    contacts 5x faster than scipy's Rotation, and than numpy's per-array overheads.
    """
    quaternions = []
    for (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) in rotations.tolist():
        trace = r00 + r11 + r22
        rows = ((1.0 + trace, r21 - r12, r02 - r20, r10 - r01),
                (r21 - r12, 1.0 + 2.0 * r00 - trace, r10 + r01, r20 + r02),
                (r02 - r20, r10 + r01, 1.0 + 2.0 * r11 - trace, r21 + r12),
                (r10 - r01, r20 + r02, r21 + r12, 1.0 + 2.0 * r22 - trace))
        quaternions.append(rows[max(range(4), key=lambda k: rows[k][k])])
    q = np.array(quaternions)
    q[q[:, 0] < 0] *= -1.0
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def proved_infeasible(contacts, mu, shape, contact_model="point"):
    """Say why no force-closure grasp exists, from theory alone, or return None.

    Only point contacts: a soft contact also resists a torque about its normal, and its
    wrench cone is not the one these arguments count.
    """
    if contact_model != "point":
        return None
    if contacts == 2:
        return ("two point contacts cannot resist a torque about the line through them: "
                "force closure in 3-D needs at least 3 point contacts with friction")
    if mu > 0:
        return None
    if isinstance(shape, Sphere):
        return ("without friction every contact force on a sphere points through its "
                "centre: no torque about the centre can be resisted")
    if isinstance(shape, Cylinder):
        return ("without friction every contact force on a cylinder's lateral surface is "
                "perpendicular to its axis: no force along the axis can be resisted")
    axes = getattr(shape, "semi_axes", None)
    if isinstance(shape, Ellipsoid) and len(np.unique(axes)) < 3:
        return ("without friction every contact force on an ellipsoid of revolution meets "
                "its axis of symmetry: no torque about that axis can be resisted")
    if contacts < 7:
        return (f"without friction {contacts} contacts give {contacts} wrenches, and "
                "positively spanning the 6-D wrench space takes at least 7")
    return None
