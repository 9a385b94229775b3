# A torus (5 cm major, 1.5 cm minor radius): non-convex, so its convex hull spans the hole.
# With surface: real (the default) contacts lie on the mesh itself, on the outer half of
# the tube; surface: hull would grasp the hull, with contacts up to 15 mm from any material.
object:
  type: mesh
  mesh_file: meshes/torus.stl
  surface: real
  facet_shrink: 0.8
contacts: 4
friction_coefficient: 0.5
cone: nonlinear
