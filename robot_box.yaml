object:
  type: polyhedron
  vertices: [[-0.025, -0.06, -0.025], [0.025, -0.06, -0.025], [-0.025, 0.06, -0.025],
             [0.025, 0.06, -0.025], [-0.025, -0.06, 0.025], [0.025, -0.06, 0.025],
             [-0.025, 0.06, 0.025], [0.025, 0.06, 0.025]]
  position: [0.7997, 0.0, 0.7119]
  facet_shrink: 0.8
contacts: 3
wrench_weights: [1, 1, 1, 1600, 1600, 1600]
friction_coefficient: 0.5
cone: linearized
cone_edges: 4
max_iterations: 100
robot:
  urdf: irb140_robotiq
  contact_faces:
    - {link: finger_1_link_3, face: "+y"}
    - {link: finger_2_link_3, face: "+y"}
    - {link: finger_middle_link_3, face: "+y"}
