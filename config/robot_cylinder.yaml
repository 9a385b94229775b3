# The paper's Fig. 21: the IRB140 arm with the Robotiq 3-finger hand (the shipped model)
# grasps a 4 cm can with its three fingertips. Positions are in the robot's base frame;
# the can's axis (its local z) lies along world y, the palm's z axis in this region.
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
