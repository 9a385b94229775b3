# The two-finger arm pinches a 4 cm cube standing on a table (the plane z = 0 of its base
# frame) with two soft pads: soft-finger force closure, the pads on the cube's faces by
# forward kinematics, and every link clear of the cube and the table by exact distances.
# Two point contacts could not hold it: nothing would resist a torque about their line.
object:
  type: polyhedron
  vertices: [[-0.02, -0.02, 0.0], [-0.02, -0.02, 0.04], [-0.02, 0.02, 0.0],
             [-0.02, 0.02, 0.04], [0.02, -0.02, 0.0], [0.02, -0.02, 0.04],
             [0.02, 0.02, 0.0], [0.02, 0.02, 0.04]]
  position: [0.45, 0.1, 0.0]
  orientation: [0.0, 0.0, 0.2588190, 0.9659258]   # 30 degrees about z
  frame_id: base_link
contacts: 2
friction_coefficient: 0.5
contact_model: soft
torsional_friction: 0.008
robot:
  urdf: arm7_parallel_gripper
  contact_faces:
    - {link: left_finger, face: "-y", collision: 3}
    - {link: right_finger, face: "-y", collision: 3}
obstacles:
  - {type: plane, point: [0, 0, 0], normal: [0, 0, 1]}
clearance: 0.002
