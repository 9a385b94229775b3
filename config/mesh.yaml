# Any mesh trimesh reads; contacts lie on the mesh itself (surface: hull for its hull).
object:
  type: mesh
  mesh_file: meshes/wedge.stl
  facet_shrink: 0.8
contacts: 4
friction_coefficient: 0.6
cone: nonlinear
