"""Force-closure synthesis on every object type, checked independently of the solver."""

import numpy as np
import pytest
import trimesh
from conftest import worst_violation

from grasp_bmi_ros.bmi import BmiResult, SequentialSdpOptions, evaluate, solve_bmi
from grasp_bmi_ros.bmi.polish import Polisher
from grasp_bmi_ros.grasp.force_closure import force_closure_program, pyramid_point
from grasp_bmi_ros.grasp.friction import INTERIOR_MARGIN
from grasp_bmi_ros.grasp.geometry import Pose
from grasp_bmi_ros.grasp.quality import verify_force_closure
from grasp_bmi_ros.grasp.unit_frame import UnitFrame
from grasp_bmi_ros.planner import GraspPlanner, problem_from_dict, synthesis
from grasp_bmi_ros.status import Status

CUBE = [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
OBJECTS = {
    "sphere": {"type": "sphere", "radius": 0.05},
    "ellipsoid": {"type": "ellipsoid", "semi_axes": [0.06, 0.04, 0.03]},
    "cylinder": {"type": "cylinder", "radius": 0.03, "height": 0.2},
    "polyhedron": {"type": "polyhedron", "vertices": (0.04 * np.array(CUBE)).tolist()},
}
# A rotation of 40 degrees about (1, 2, 3) and a position far from the origin.
TILTED = {"position": [3.0, -2.0, 1.5], "orientation": [0.0911, 0.1822, 0.2733, 0.9397]}
PLANNER = GraspPlanner()


def independent_check(problem, result):
    """Re-verify a result from its JSON alone: the planner's word is not taken."""
    data = result.to_dict()
    contacts = data["contacts"]
    points = np.array([c["position"] for c in contacts])
    normals = np.array([c["normal"] for c in contacts])
    forces = np.array([c["force"] for c in contacts])
    edges = ([np.array(c["cone_edges"]) for c in contacts]
             if problem.cone == "linearized" else None)
    check = verify_force_closure(points, normals, forces, problem.friction_coefficient,
                                 problem.object.pose.position, edges=edges, tol=1e-5,
                                 frame_rotation=problem.object.pose.rotation)
    assert check.ok, check.reasons
    local = problem.object.pose.to_local(points)
    assert np.all(problem.object.shape.region_distance(local) < 1e-6)
    assert np.allclose(problem.object.shape.outward_normal(local),
                       problem.object.pose.vector_to_local(normals), atol=1e-6)
    assert data["q1"] == pytest.approx(check.q1, rel=1e-9)
    return check


@pytest.mark.parametrize("cone", ["nonlinear", "linearized"])
@pytest.mark.parametrize("kind", sorted(OBJECTS))
def test_every_object_and_cone_gives_a_verified_grasp(kind, cone):
    problem = problem_from_dict({"object": {**OBJECTS[kind], **TILTED}, "cone": cone})
    result = PLANNER.plan(problem)
    assert result.status == "converged", result.message
    assert len(result.contacts) == 4
    independent_check(problem, result)
    if cone == "linearized":
        assert result.num_cone_edges == 4
        assert all(len(c.cone_edges) == 4 for c in result.contacts)


@pytest.mark.parametrize("cone", ["linearized", "nonlinear"])
def test_moving_the_object_moves_the_grasp_and_keeps_q1(cone):
    # Cones, and the pyramids that bound a nonlinear cone's Q1, move with the object, so
    # Q1 is invariant (torques are taken about object.position).
    still = problem_from_dict({"object": OBJECTS["cylinder"], "seed": 4, "cone": cone})
    moved = problem_from_dict({"object": {**OBJECTS["cylinder"], **TILTED}, "seed": 4,
                               "cone": cone})
    a, b = PLANNER.plan(still), PLANNER.plan(moved)
    assert a.status == b.status == "converged"
    assert b.q1 == pytest.approx(a.q1, rel=1e-6)
    assert (b.q1_upper is None) == (cone == "linearized")
    if cone == "nonlinear":
        assert b.q1_upper == pytest.approx(a.q1_upper, rel=1e-6) and a.q1 <= a.q1_upper
    expected = moved.object.pose.to_world(np.array([c.position for c in a.contacts]))
    assert np.allclose([c.position for c in b.contacts], expected, atol=1e-7)


def test_mesh_file_made_here_is_grasped_on_its_hull(tmp_path):
    trimesh.creation.box(extents=[0.08, 0.05, 0.03]).export(tmp_path / "box.stl")
    problem = problem_from_dict({"object": {"type": "mesh", "mesh_file": "box.stl"}},
                                base_dir=tmp_path)
    result = PLANNER.plan(problem)
    assert result.status == "converged", result.message
    independent_check(problem, result)


@pytest.mark.parametrize("size", [0.01, 0.1, 1.0])
@pytest.mark.parametrize("kind", ["sphere", "polyhedron"])
def test_objects_from_1_cm_to_1_m_far_away_solve_alike(kind, size):
    obj = dict(OBJECTS[kind])
    if kind == "sphere":
        obj["radius"] = size / 2
    else:
        obj["vertices"] = (size / 2 * np.array(CUBE)).tolist()
    obj["position"] = [100.0, -50.0, 20.0]
    outcomes = []
    for seed in range(3):
        problem = problem_from_dict({"object": obj, "seed": seed})
        result = PLANNER.plan(problem)
        if result.status == "converged":
            independent_check(problem, result)
        outcomes.append(result.status)
    assert outcomes == ["converged"] * 3


@pytest.mark.parametrize("problem", [
    {"object": OBJECTS["sphere"], "contacts": 2, "friction_coefficient": 1.0},
    {"object": OBJECTS["sphere"], "friction_coefficient": 0.0},
    {"object": OBJECTS["sphere"], "friction_coefficient": 0.0, "cone": "linearized"},
])
def test_problems_without_force_closure_are_never_reported_converged(problem):
    result = PLANNER.plan(problem_from_dict({**problem, "max_iterations": 20}))
    assert result.status in ("infeasible", "not_converged")
    assert result.message


def test_synthesis_reports_progress_and_can_be_cancelled():
    seen = []
    problem = problem_from_dict({"object": OBJECTS["ellipsoid"], "cone": "linearized"})
    # Asked right after the first relaxation: the polish that would end the run there
    # (it does on this problem) is not tried.
    result = PLANNER.plan(problem, progress=seen.append, should_stop=lambda: len(seen) >= 1)
    assert result.status == "cancelled"
    assert [p.iteration for p in seen] == [0]
    assert seen[-1].sdp_calls == result.sdp_calls == 1
    assert result.contacts == []


def test_result_json_has_the_contract_fields():
    result = PLANNER.plan(problem_from_dict({"object": OBJECTS["sphere"],
                                             "cone": "linearized"}))
    data = result.to_dict()
    for key in ("status", "object", "friction_coefficient", "cone", "num_cone_edges",
                "contacts", "q1", "sdp_calls", "rank_gap", "solve_seconds",
                "build_seconds"):
        assert key in data
    assert set(data["contacts"][0]) == {"position", "normal", "force", "cone_edges"}
    assert data["object"]["radius"] == 0.05


def test_a_polished_grasp_that_fails_verification_is_never_reported(monkeypatch):
    import dataclasses

    import grasp_bmi_ros.planner.verification as verification
    real = verification.verify_force_closure

    def failing(*args, **kwargs):
        return dataclasses.replace(real(*args, **kwargs), ok=False, reasons=["refused"])

    monkeypatch.setattr(verification, "verify_force_closure", failing)
    problem = problem_from_dict({"object": OBJECTS["sphere"], "max_iterations": 4,
                                 "attempts": 1})
    result = GraspPlanner().plan(problem)
    assert result.status == "not_converged"
    assert result.message == "independent check failed: refused"


def test_recording_verdicts_copies_reasons_and_keeps_what_they_did_not_check():
    from grasp_bmi_ros.planner.result import Contact, GraspResult
    from grasp_bmi_ros.planner.verification import GraspVerdict, PostureVerdict

    grasp = GraspVerdict({"force_closure": True, "reasons": [], "lp_margin": None}, 0.5,
                         "exact for the linearized cones", [Contact([0, 0, 1], [0, 0, 1],
                                                                    [0, 0, -1])], exact=True)
    posture = PostureVerdict({"j": 0.1}, {}, ["link l1 penetrates the object"])
    result = GraspResult(status="not_converged", q1_upper=0.9, min_clearance=0.02)
    result.record(grasp, posture)
    assert result.q1 == 0.5 and result.q1_upper == 0.9 and result.min_clearance == 0.02
    assert list(result.verification) == ["force_closure", "reasons", "lp_margin", "posture"]
    assert result.verification["posture"] is False
    assert result.verification["reasons"] == ["link l1 penetrates the object"]
    assert grasp.verification["reasons"] == []  # the verdict is not changed by recording
    result.record(GraspVerdict(grasp.verification, 0.4, "bound", [], exact=False,
                               q1_upper=0.6))
    assert result.q1_upper == 0.6 and "posture" not in result.verification


@pytest.mark.parametrize("kind, n_edges, gamma", [("sphere", 4, 0.0), ("ellipsoid", 3, 0.0),
                                                  ("polyhedron", 6, 0.0),
                                                  ("cylinder", 4, 0.1)])
def test_pyramids_about_a_circular_cone_grasp_solve_the_linearized_bmi(kind, n_edges, gamma):
    # The mapped point must satisfy every row of eq. 12-14 (and 8a-8d) as well as x
    # satisfies the circular program, with weights strictly above w_min.
    shape = problem_from_dict({"object": OBJECTS[kind]}).object.shape
    frame_shape = UnitFrame(shape, Pose()).unit
    options = (0.5, n_edges, 0.01, gamma)
    circular, circular_grasp = force_closure_program(frame_shape, 4, options[0], "nonlinear",
                                                     *options[1:])
    pyramid, pyramid_grasp = force_closure_program(frame_shape, 4, options[0], "linearized",
                                                   *options[1:])
    bmi = solve_bmi(circular, SequentialSdpOptions(seed=1))
    assert bmi.status == "converged"
    x = pyramid_point(pyramid, pyramid_grasp, circular, circular_grasp, bmi.x, 0.5)
    assert worst_violation(pyramid, x) <= max(worst_violation(circular, bmi.x), 1e-12) * 10
    weights = evaluate(np.array([c.weights for c in pyramid_grasp.cones]), x)
    assert weights.min() > 1.1 * INTERIOR_MARGIN / n_edges
    # The same forces, or (the ellipsoid's floor asks f_n below 1) all scaled up alike.
    mapped, solved = evaluate(pyramid_grasp.forces, x), evaluate(circular_grasp.forces, bmi.x)
    scale = np.sum(mapped * solved) / np.sum(solved * solved)
    assert scale >= 1.0 - 1e-12 and np.allclose(mapped, scale * solved, atol=1e-12)
    # (Up to the polish tolerance, 1e-7, on the others.)
    assert (scale > 1.0 + 1e-6) == (kind == "ellipsoid")


def test_a_linearized_plan_falls_back_to_algorithm_1_on_the_pyramids(monkeypatch):
    # Every circular-cone grasp mapped 0.1 off the surface: _accept refuses them all, and
    # the plan still converges, on the linearized program, with its own verified grasp.
    problem = problem_from_dict({"object": OBJECTS["sphere"], "cone": "linearized",
                                 "max_iterations": 8, "attempts": 1})

    def off_surface(*args):
        x = pyramid_point(*args)
        x[:3] += 0.1
        return x
    monkeypatch.setattr(synthesis, "pyramid_point", off_surface)
    runs = []
    real_solve = synthesis.solve_bmi
    monkeypatch.setattr(synthesis, "solve_bmi", lambda relaxation, *args: runs.append(
        relaxation) or real_solve(relaxation, *args))
    result = GraspPlanner().plan(problem)
    assert result.status == "converged", result.message
    independent_check(problem, result)
    assert len(runs) == 2 and runs[0].program.num_variables < runs[1].program.num_variables


def test_infeasible_shrunk_circular_cones_prove_nothing_about_pyramids(monkeypatch):
    # As if the shrunk circular cones had no grasp: the cones of mu itself are solved
    # (feasible here, so no claim), and Algorithm 1 on the pyramids plans as before.
    problem = problem_from_dict({"object": OBJECTS["ellipsoid"], "cone": "linearized"})
    real_solve = synthesis.solve_bmi

    def circular_infeasible(relaxation, *args):
        if relaxation.program.num_variables < 50:  # the circular program
            return BmiResult(status=Status.INFEASIBLE, sdp_calls=1)
        return real_solve(relaxation, *args)

    monkeypatch.setattr(synthesis, "solve_bmi", circular_infeasible)
    proofs = []
    real_proof = GraspPlanner._circumscribing_proof
    monkeypatch.setattr(GraspPlanner, "_circumscribing_proof",
                        lambda *args: proofs.append(real_proof(*args)) or proofs[-1])
    result = GraspPlanner().plan(problem)
    assert [proof.infeasibility_certified for proof in proofs] == [False]
    assert result.status == "converged", result.message
    independent_check(problem, result)


def test_the_circumscribing_proof_is_solved_once_per_call_whatever_the_attempts(monkeypatch):
    # Every attempt's circular run "infeasible", every pyramids' run unconverged: three
    # attempts, one proof (it does not depend on the seed), and a new call solves its own.
    problem = problem_from_dict({"object": OBJECTS["sphere"], "cone": "linearized",
                                 "attempts": 3})

    def unconverged(relaxation, *args):
        status = Status.INFEASIBLE if relaxation.program.num_variables < 50 \
            else Status.NOT_CONVERGED
        return BmiResult(status=status, sdp_calls=1)

    monkeypatch.setattr(synthesis, "solve_bmi", unconverged)
    proofs = []
    real_proof = GraspPlanner._circumscribing_proof
    monkeypatch.setattr(GraspPlanner, "_circumscribing_proof",
                        lambda *args: proofs.append(real_proof(*args)) or proofs[-1])
    planner = GraspPlanner()
    result = planner.plan(problem)
    assert result.attempts == 3 and result.status == "not_converged"
    assert len(proofs) == 1 and not proofs[0].infeasibility_certified
    # 3 circular runs, 3 pyramids' runs, 1 proof
    assert result.sdp_calls == 7
    planner.plan(problem)
    assert len(proofs) == 2


def test_smooth_objects_solve_a_looser_first_relaxation_and_faceted_ones_the_default(
        monkeypatch):
    real_solve, tolerances = synthesis.solve_bmi, []

    def recorded(relaxation, options, *args):
        tolerances.append(options.first_relaxation_tolerance)
        return real_solve(relaxation, options, *args)

    monkeypatch.setattr(synthesis, "solve_bmi", recorded)
    for name in ("sphere", "polyhedron"):
        result = GraspPlanner().plan(problem_from_dict({"object": OBJECTS[name]}))
        assert result.status == "converged", result.message
    assert tolerances == [synthesis.SMOOTH_FIRST_RELAXATION_TOLERANCE,
                          SequentialSdpOptions().first_relaxation_tolerance]


def test_pinned_facets_hold_on_the_circular_cones_too():
    # contact i on facet i of the cube: the circular run keeps the pyramids' pins.
    normals = None
    for cone in ("linearized", "nonlinear"):
        problem = problem_from_dict({"object": OBJECTS["polyhedron"], "cone": cone,
                                     "attempts": 1})
        normals = np.array([f.normal for f in problem.object.shape.facets])
        result = GraspPlanner().plan(problem, facets=(0, 1, 2, 3))
        assert result.status == "converged", result.message
        assert [int(np.argmax(normals @ c.normal)) for c in result.contacts] == [0, 1, 2, 3]


def test_a_rejected_circular_candidate_is_not_left_in_a_cancelled_result(monkeypatch):
    # Every circular candidate fails the check, then a stop comes before the pyramids'
    # run: the result has no grasp, not the rejected one.
    import dataclasses

    problem = problem_from_dict({"object": OBJECTS["ellipsoid"], "cone": "linearized"})
    real_verify = synthesis.verify_grasp

    def refusing(*args):
        verdict = real_verify(*args)
        return dataclasses.replace(verdict, verification=dict(
            verdict.verification, reasons=["refused"]))

    monkeypatch.setattr(synthesis, "verify_grasp", refusing)
    real_solve, runs = synthesis.solve_bmi, []

    def counted(*args):
        runs.append(args[0])
        return real_solve(*args)

    monkeypatch.setattr(synthesis, "solve_bmi", counted)
    result = GraspPlanner().plan(problem, should_stop=lambda: len(runs) >= 2)
    assert len(runs) == 2 and result.status == "cancelled", result.message
    assert result.contacts == [] and result.q1 is None and result.verification is None


def test_where_a_friction_cone_binds_at_its_boundary_newton_steps_polish_alone(monkeypatch):
    # Seeds 3 and 4 of the peers' nonlinear cylinder: their polishes took 6 QPs each while
    # a Lorentz cone on its boundary bound only once a step had violated it.
    monkeypatch.setattr(Polisher, "_step", lambda *args: pytest.fail("a QP was solved"))
    planner = GraspPlanner()
    for seed in (3, 4):
        problem = problem_from_dict({
            "object": {"type": "cylinder", "radius": 0.03, "height": 0.2,
                       "position": [0.5, 0.0, 0.1]},
            "contacts": 4, "friction_coefficient": 0.5, "cone": "nonlinear", "seed": seed})
        result = planner.plan(problem)
        assert result.status == Status.CONVERGED and result.polished
        independent_check(problem, result)


def test_a_first_relaxation_without_a_solution_names_the_solver_and_its_status(monkeypatch):
    # Clarabel ends the first SDP with InsufficientProgress (no point, no certificate):
    # the plan says so, and no grasp is reported.
    from grasp_bmi_ros.bmi.relaxation import SdpSolution, SemidefiniteRelaxation

    def stopped(self, q, tolerance=None, should_stop=None):
        return SdpSolution(Status.FAILED, "InsufficientProgress", np.zeros(self.num_lifted),
                           0.0, 7)

    monkeypatch.setattr(SemidefiniteRelaxation, "solve", stopped)
    result = GraspPlanner().plan(problem_from_dict({"object": OBJECTS["sphere"],
                                                    "attempts": 2}))
    assert result.status == "not_converged" and result.contacts == []
    assert result.message.startswith("clarabel-direct stopped on the first relaxation without "
                                     "a solution (InsufficientProgress)"), result.message
    assert result.attempts == 2


def rod_pinch(radius, **changes):
    """arm7's soft pads across an upright 25 cm rod (README: What epsilon asks for)."""
    return problem_from_dict({
        "object": {"type": "cylinder", "radius": radius, "height": 0.25,
                   "position": [0.45, 0.1, 0.1]},
        "contacts": 2, "friction_coefficient": 0.5, "contact_model": "soft",
        "torsional_friction": 0.008, **changes,
        "robot": {"urdf": "arm7_parallel_gripper", "contact_faces": [
            {"link": "left_finger", "face": "-y", "collision": 3},
            {"link": "right_finger", "face": "-y", "collision": 3}]}})


def test_a_thin_rod_pinch_is_told_about_epsilon_and_plans_with_a_lower_one():
    from grasp_bmi_ros.grasp.force_closure import wrench_scale
    # Half-length over radius 20.8 and 12.5, against sqrt(2 (1 + 0.25) / 0.01) = 15.8.
    thin, thick = rod_pinch(0.006), rod_pinch(0.01)
    note = synthesis._thin_pinch_note(thin, wrench_scale(thin.object.shape))
    assert "20.9 times longer than thick, past the 15.8" in note and "0.001" in note
    assert synthesis._thin_pinch_note(thick, wrench_scale(thick.object.shape)) == ""
    # The pinch the note points to exists: at eps 0.001 it is planned and verified.
    result = GraspPlanner().plan(rod_pinch(0.006, epsilon=0.001))
    assert result.status == "converged", result.message
    assert result.verification["force_closure"] and result.verification["posture"]
