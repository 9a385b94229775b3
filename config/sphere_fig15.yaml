# The sphere of Fig. 15-17 for `grasp-bmi optimize`: 3 contacts on a unit sphere,
# mu = 0.5, linearized cones of 4 edges (the problem bench/bench_optimization.py runs).
object:
  type: sphere
  radius: 1.0
contacts: 3
friction_coefficient: 0.5
cone: linearized
cone_edges: 4
