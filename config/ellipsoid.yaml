object:
  type: ellipsoid
  semi_axes: [0.06, 0.04, 0.03]
  position: [0.4, 0.1, 0.2]
  orientation: [0.0, 0.0, 0.3826834, 0.9238795]   # 45 degrees about z
contacts: 4
friction_coefficient: 0.5
cone: linearized
cone_edges: 4
