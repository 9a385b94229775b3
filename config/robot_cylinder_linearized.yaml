# Fig. 21-23 of the paper: the IRB140 arm with the Robotiq 3-finger hand grasps a 4 cm can
# with its three fingertips (robot_cylinder.yaml), here with the linearized cones that
# grasp-bmi optimize needs (the SOS bound of eq. 28 is over the cone edges of eq. 22).
# Positions are in the robot's base frame; the can's axis (its local z) lies along world y.
object:
  type: cylinder
  radius: 0.02
  height: 0.2
  position: [0.7997, 0.0, 0.7119]
  orientation: [-0.7071068, 0.0, 0.0, 0.7071068]
contacts: 3
# Torques weighed against the can's radius (1/0.02^2): with these grasp-bmi optimize
# centres the grasp as in the paper's Fig. 22; the identity spreads the contacts along
# the can (README, Grasp quality optimisation). They change what Q1 measures, not plans.
wrench_weights: [1, 1, 1, 2500, 2500, 2500]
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
