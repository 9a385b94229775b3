# The two-finger scenario: arm7_parallel_gripper pinches a T-piece (config/meshes/
# make_t_piece.py: 6 x 3 x 6 cm, non-convex) standing on the table z = 0, seen only as the
# noisy points of two cameras (0.5 mm noise; no points on the bottom or where the stem
# hides the foot). Soft fingers (two point contacts never hold anything), the pads' inner
# faces (collision 3 of each finger), 2 mm clear of the table and of the object.
object:
  type: point_cloud
  points_file: meshes/t_piece_cloud.pcd
  noise: 0.0005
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
