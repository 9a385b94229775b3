# The Fig. 21 can (robot_cylinder.yaml) with the table the robot stands on (the plane
# z = 0 of its base frame) and 5 mm of clearance between every link and the can or the
# table. The exact check (FCL) confirms it; the contact fingertips touch the can.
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
  - {type: plane, point: [0, 0, 0], normal: [0, 0, 1]}
clearance: 0.005
