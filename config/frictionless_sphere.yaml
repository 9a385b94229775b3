# No force-closure grasp exists: without friction every force passes through the centre.
# grasp-bmi plan says so (status infeasible, with this reason) before any SDP.
object:
  type: sphere
  radius: 0.05
contacts: 4
friction_coefficient: 0.0
cone: nonlinear
