# The Fig. 21 can (robot_cylinder.yaml) lying on a box table: the table's top (z = 0.6919)
# is 2 cm under the can's axis, just under the can (radius 2 cm), and the table stays clear
# of the robot's base. An infinite plane there is impossible (the arm's shoulder is below
# it); a box is not. 2 mm of clearance between every link and the can or the table.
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
  - {type: box, size: [0.3, 0.4, 0.05], position: [0.85, 0.0, 0.6669]}
clearance: 0.002
