# A pebble: the hull of 14 jittered points on an ellipsoid of semi-axes 6, 4.5 and 3.5 cm
# (24 triangular facets, no symmetry), 3 contacts, linearized cones: the second
# polyhedron of bench/bench_optimization.py, whose best grasp is not known in advance.
object:
  type: polyhedron
  vertices:
    - [0.0104, -0.011, 0.0334]
    - [-0.0366, 0.0148, 0.0252]
    - [0.0402, 0.0128, 0.024]
    - [-0.0244, -0.0326, 0.0195]
    - [-0.0165, 0.041, 0.0107]
    - [0.0492, -0.0246, 0.006]
    - [-0.0594, -0.0057, 0.0023]
    - [0.0341, 0.037, 0.0016]
    - [-0.0145, -0.0429, -0.0065]
    - [-0.0401, 0.0303, -0.0111]
    - [0.0533, -0.0068, -0.0152]
    - [-0.0273, -0.0232, -0.0254]
    - [0.0023, 0.0214, -0.0308]
    - [0.0116, -0.0182, -0.0313]
contacts: 3
friction_coefficient: 0.5
cone: linearized
cone_edges: 4
