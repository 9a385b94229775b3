# The diamond of Fig. 18-20: a brilliant-like cut with 25 facets (an octagonal girdle of
# radius 1, a table turned by 22.5 degrees at height 0.35, a culet at -0.9), 3 contacts,
# linearized cones: the object of bench/bench_optimization.py's binary search.
object:
  type: polyhedron
  vertices:
    - [1.0, 0.0, 0.0]
    - [0.707107, 0.707107, 0.0]
    - [0.0, 1.0, 0.0]
    - [-0.707107, 0.707107, 0.0]
    - [-1.0, 0.0, 0.0]
    - [-0.707107, -0.707107, 0.0]
    - [-0.0, -1.0, 0.0]
    - [0.707107, -0.707107, 0.0]
    - [0.508134, 0.210476, 0.35]
    - [0.210476, 0.508134, 0.35]
    - [-0.210476, 0.508134, 0.35]
    - [-0.508134, 0.210476, 0.35]
    - [-0.508134, -0.210476, 0.35]
    - [-0.210476, -0.508134, 0.35]
    - [0.210476, -0.508134, 0.35]
    - [0.508134, -0.210476, 0.35]
    - [0.0, 0.0, -0.9]
contacts: 3
friction_coefficient: 0.5
cone: linearized
cone_edges: 4
