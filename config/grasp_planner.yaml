# Defaults of the grasp_planner node, for
#   ros2 run grasp_bmi_ros grasp_planner --ros-args --params-file grasp_planner.yaml
# They equal the defaults the node declares (a test keeps the two in step), so copy this
# file and edit what you need. The problem schema of `grasp-bmi plan`, flattened; write
# numbers as floats (0.0, not 0) where the node expects doubles.
/**:
  ros__parameters:
    object:
      type: sphere                   # sphere | ellipsoid | cylinder | polyhedron | mesh | point_cloud
      radius: 0.05                   # sphere, cylinder [m]
      semi_axes: [0.06, 0.04, 0.03]  # ellipsoid, along the object's x, y, z [m]
      height: 0.2                    # cylinder, along the object's z axis [m]
      # polyhedron: x y z of each vertex in turn (here an 8 cm cube) [m]
      vertices: [-0.04, -0.04, -0.04, -0.04, -0.04, 0.04, -0.04, 0.04, -0.04,
                 -0.04, 0.04, 0.04, 0.04, -0.04, -0.04, 0.04, -0.04, 0.04,
                 0.04, 0.04, -0.04, 0.04, 0.04, 0.04]
      mesh_file: ""                  # mesh: any file trimesh reads
      surface: real                  # mesh: real (contacts on the mesh) | hull
      points_file: ""                # point_cloud: PLY, PCD, XYZ/CSV or NPY
      noise: 0.0                     # point_cloud: sensor noise std dev [m]
      facet_shrink: 0.8              # polyhedron, mesh, point_cloud: part of each facet
      position: [0.0, 0.0, 0.0]      # in frame_id [m]
      orientation: [0.0, 0.0, 0.0, 1.0]  # quaternion x, y, z, w
      frame_id: world                # frame of the pose, the contacts and the markers
    contacts: 4
    friction_coefficient: 0.5
    cone: nonlinear                  # nonlinear | linearized
    cone_edges: 4                    # linearized only
    epsilon: 0.01                    # G G' >= epsilon I, for the object scaled to unit size
    seed: 0
    contact_model: point             # point | soft (also resists torsion about the normal)
    torsional_friction: 0.0          # soft: gamma [m]; 0.0: not given (point)
    solver: clarabel-direct          # or a cvxpy solver installed: SCS | CLARABEL | MOSEK
    # With a robot: obstacles the links keep clear of, by clearance [m].
    clearance: 0.0
    obstacles:
      planes: []                     # px py pz nx ny nz of each (point, normal) [m]
      boxes: []                      # sx sy sz x y z qx qy qz qw of each [m]
    # URDF text. Empty: no robot, or the shipped IRB140 + Robotiq 3-finger hand when
    # robot.contact_links names links.
    robot_description: ""
    robot:
      base_link: ""                  # empty: the URDF's root link
      contact_links: []              # one per contact, e.g. [finger_1_link_3, ...]
      contact_faces: []              # one per link: +x | -x | +y | -y | +z | -z | ''
      contact_collisions: []         # per link: collision index, -1 default; []: defaults
      contact_margins: []            # per link: margin (0.1 default); []: defaults
      package_paths: []              # NAME=FOLDER per package of package:// meshes
      self_collision: true           # check and avoid collisions between the links
      allowed_collisions: []         # link pairs never checked: [a1, b1, a2, b2, ...]
      touch_links: []                # links that may touch the object ...
      touch_depth: 0.0               # ... and reach this far into it [m]
    optimize:
      method: alternation            # alternation | binary-search
      iterations: 20
    joint_states_rate: 1.0           # Hz; 0: publish each planned posture once
