# The default problem: four contacts on a 5 cm sphere, nonlinear friction cones.
object:
  type: sphere
  radius: 0.05
  position: [0.0, 0.0, 0.0]
  orientation: [0.0, 0.0, 0.0, 1.0]   # x, y, z, w (ROS order)
contacts: 4
friction_coefficient: 0.5
cone: nonlinear
epsilon: 0.01
seed: 0
