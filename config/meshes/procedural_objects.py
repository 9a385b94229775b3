"""Non-convex test objects made by trimesh, shared by the tests, the benches and the cloud.

Each hull spans a hole or a concavity, so a grasp on the hull would put contacts in the
air: test/test_surfaces.py, bench/bench_objects.py and make_l_bracket_cloud.py use them.
trimesh (1.6 s to import) is imported when an object is made.
"""

import numpy as np


def torus():
    """Return a 5 cm torus with a 1.5 cm tube."""
    import trimesh

    return trimesh.creation.torus(0.05, 0.015, major_sections=32, minor_sections=16)


def mug():
    """Return a cup (revolved profile, 1 cm bottom, 5 mm wall) with a ring handle."""
    import trimesh

    profile = [[0, 0], [0.04, 0], [0.04, 0.1], [0.035, 0.1], [0.035, 0.01], [0, 0.01]]
    cup = trimesh.creation.revolve(profile, sections=48)
    handle = trimesh.creation.torus(0.025, 0.006, major_sections=32, minor_sections=12)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([0.045, 0, 0.05])
    return trimesh.boolean.union([cup, handle])


def l_bracket():
    """Return a 10 x 4 x 1 cm base with a 1 x 4 x 6 cm upright, one watertight mesh."""
    import trimesh

    base = trimesh.creation.box(extents=[0.10, 0.04, 0.01])
    base.apply_translation([0.05, 0, 0.005])
    upright = trimesh.creation.box(extents=[0.01, 0.04, 0.06])
    upright.apply_translation([0.005, 0, 0.03])
    return trimesh.boolean.union([base, upright])


def bowl():
    """Return a hemispherical shell, radius 6 cm, 4 mm wall, open at the top."""
    import trimesh

    angles = np.linspace(0, np.pi / 2, 12)
    outer = np.column_stack([0.06 * np.sin(angles), -0.06 * np.cos(angles)])
    inner = np.column_stack([0.056 * np.sin(angles), -0.056 * np.cos(angles)])[::-1]
    return trimesh.creation.revolve(np.vstack([outer, inner]), sections=32)
