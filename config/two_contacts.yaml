# No force-closure grasp exists: two point contacts cannot resist a torque about their line.
# grasp-bmi plan says so (status infeasible, with this reason) before any SDP.
object:
  type: sphere
  radius: 0.05
contacts: 2
friction_coefficient: 1.0
cone: nonlinear
