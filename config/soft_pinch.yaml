# Two soft fingers pinch an 8 cm cube. Soft-finger contacts also resist a torsion
# |tau| <= gamma f_n about each normal; gamma = torsional_friction is a length: N m of
# torsion per N of normal force (1 cm here, a fingertip patch of about 1.5 cm radius).
# Two point contacts cannot hold anything: nothing resists a torque about their line.
object:
  type: polyhedron
  vertices: [[-0.04, -0.04, -0.04], [-0.04, -0.04, 0.04], [-0.04, 0.04, -0.04],
             [-0.04, 0.04, 0.04], [0.04, -0.04, -0.04], [0.04, -0.04, 0.04],
             [0.04, 0.04, -0.04], [0.04, 0.04, 0.04]]
contacts: 2
friction_coefficient: 0.5
contact_model: soft
torsional_friction: 0.01
