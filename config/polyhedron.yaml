# A 10 cm cube; contacts on the middle 80% of its faces, the faces chosen by the solver.
object:
  type: polyhedron
  vertices: [[-0.05, -0.05, -0.05], [0.05, -0.05, -0.05], [-0.05, 0.05, -0.05],
             [0.05, 0.05, -0.05], [-0.05, -0.05, 0.05], [0.05, -0.05, 0.05],
             [-0.05, 0.05, 0.05], [0.05, 0.05, 0.05]]
  facet_shrink: 0.8
contacts: 4
friction_coefficient: 0.5
cone: linearized
cone_edges: 4
