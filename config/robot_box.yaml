# A robot grasping a polyhedron: the IRB140 arm and Robotiq 3-finger hand of Fig. 21-23
# on a 5 x 12 x 5 cm box where robot_cylinder_linearized.yaml has its can (robot base
# frame, long side along world y). plan chooses the fingers' facets first (README,
# "A robot on a polyhedron"): on the box the hand's fingers 1 and 2 end on one 5 x 5 cm
# end, the middle finger on the other. Without that choice Algorithm 1 did not converge
# here (rank gap 11.6 after 100 iterations). optimize then climbs on those facets and
# tries others the hand may reach.
object:
  type: polyhedron
  vertices: [[-0.025, -0.06, -0.025], [0.025, -0.06, -0.025], [-0.025, 0.06, -0.025],
             [0.025, 0.06, -0.025], [-0.025, -0.06, 0.025], [0.025, -0.06, 0.025],
             [-0.025, 0.06, 0.025], [0.025, 0.06, 0.025]]
  position: [0.7997, 0.0, 0.7119]
  facet_shrink: 0.8
contacts: 3
# Torques weighed against the box's half-width (1/0.025^2), as for the can.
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
