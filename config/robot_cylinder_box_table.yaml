# The Fig. 21 can (robot_cylinder.yaml) lying on a box table 15 mm below it (top at
# z = 0.6769), with 2 mm of clearance between every link and the can or the table. The
# arm reaches the can from below (its palm cannot face down there): one finger passes
# under the can, so the gap must take a 10 mm finger and twice the clearance. With the
# table touching the can (test/data/robot_cylinder_box_table.yaml) or 10 mm below it,
# the planner does not converge. The table stays clear of the robot's base.
object:
  type: cylinder
  radius: 0.02
  height: 0.2
  position: [0.7997, 0.0, 0.7119]
  orientation: [-0.7071068, 0.0, 0.0, 0.7071068]
contacts: 3
friction_coefficient: 0.5
cone: nonlinear
max_iterations: 100
robot:
  urdf: irb140_robotiq
  contact_faces:
    - {link: finger_1_link_3, face: "+y"}
    - {link: finger_2_link_3, face: "+y"}
    - {link: finger_middle_link_3, face: "+y"}
obstacles:
  - {type: box, size: [0.3, 0.4, 0.05], position: [0.85, 0.0, 0.6519]}
clearance: 0.002
