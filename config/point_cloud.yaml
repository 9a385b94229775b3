# An L-bracket (10 x 4 cm base, 6 cm upright, 1 cm thick) measured as 8000 points with
# 0.5 mm Gaussian noise (binary PCD). The surface is reconstructed from the points; the
# contacts land on the bracket's faces, within a fraction of a millimetre of them.
object:
  type: point_cloud
  points_file: meshes/l_bracket_cloud.pcd
  noise: 0.0005             # sensor noise std dev [m]
  facet_shrink: 0.8
contacts: 4
friction_coefficient: 0.5
cone: nonlinear
