#!/usr/bin/env python3
"""The IK peer of bench_ik_peers.py: pydrake InverseKinematics + SNOPT with restarts.

Runs in a venv with pydrake (it imports nothing of the project):

    ~/peers-venv/bin/python bench/peer_snopt_ik.py JOB.json OUT.json

JOB.json: {"urdf", "base_link", "link", "point", "targets", "restarts", "box", "check",
"seed"}. One InverseKinematics program on the URDF (joint limits on, the link point in
the box target +- ``box``), built once; each target only moves the box. SNOPT starts
from up to ``restarts`` guesses uniform in the joint limits and stops at the first whose
posture drake's own forward kinematics puts within ``check`` of the target (what a user
would do; the bench then judges every posture by the project's yourdfpy check).
OUT.json: per target the wall and CPU seconds of all its solves, the number of solves,
whether SNOPT reported success and the last posture ({joint: value}).
"""

import json
import sys
import time

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.solvers import SnoptSolver


def main():
    job = json.loads(open(sys.argv[1]).read())
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(job["urdf"])
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(job["base_link"]))
    plant.Finalize()
    context = plant.CreateDefaultContext()
    frame, world = plant.GetFrameByName(job["link"]), plant.world_frame()
    point = np.array(job["point"], dtype=float)
    build = time.perf_counter()
    ik = InverseKinematics(plant, with_joint_limits=True)
    box = job["box"]
    binding = ik.AddPositionConstraint(frame, point, world, -box * np.ones(3), box * np.ones(3))
    program, q = ik.prog(), ik.q()
    build = time.perf_counter() - build
    joints = [plant.get_joint(index) for index in plant.GetJointIndices()
              if plant.get_joint(index).num_positions() == 1]
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    lower = np.where(np.isfinite(lower), lower, -np.pi)
    upper = np.where(np.isfinite(upper), upper, np.pi)
    rng = np.random.default_rng(job["seed"])
    solver = SnoptSolver()
    rows = []
    for target in np.array(job["targets"], dtype=float):
        wall, cpu = time.perf_counter(), time.process_time()
        binding.evaluator().set_bounds(target - box, target + box)
        reported, solves = False, 0
        for _ in range(job["restarts"]):
            result = solver.Solve(program, rng.uniform(lower, upper), None)
            solves += 1
            values = result.GetSolution(q)
            plant.SetPositions(context, values)
            reached = plant.CalcPointsPositions(context, frame, point, world)[:, 0]
            reported = bool(result.is_success())
            if np.linalg.norm(reached - target) <= job["check"]:
                break
        rows.append({"seconds": time.perf_counter() - wall,
                     "cpu_seconds": time.process_time() - cpu, "solves": solves,
                     "reported": reported,
                     "posture": {j.name(): float(values[j.position_start()]) for j in joints}})
    with open(sys.argv[2], "w") as stream:
        json.dump({"build_seconds": build, "targets": rows}, stream)


if __name__ == "__main__":
    main()
