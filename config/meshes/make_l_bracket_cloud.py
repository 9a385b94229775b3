"""Write l_bracket_cloud.pcd: an L-bracket sampled as a depth sensor would, 0.5 mm noise.

The bracket is a 10 x 4 x 1 cm base with a 1 x 4 x 6 cm upright at one end: non-convex,
so its convex hull has a facet across the inside of the L that no contact may use.
20000 points: with 8000 the reconstruction resolves only two faces.
Run from the repository root: python config/meshes/make_l_bracket_cloud.py
"""

from pathlib import Path

import numpy as np
from procedural_objects import l_bracket
import trimesh

POINTS = 20000
NOISE = 0.0005


def main():
    """Sample the bracket's surface, add the noise, write a binary PCD beside this file."""
    points = trimesh.sample.sample_surface(l_bracket(), POINTS, seed=0)[0]
    points = points + np.random.default_rng(0).normal(0.0, NOISE, points.shape)
    header = ("# .PCD v0.7 - an L-bracket sampled with 0.5 mm noise\nVERSION 0.7\n"
              "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
              f"WIDTH {POINTS}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {POINTS}\n"
              "DATA binary\n")
    path = Path(__file__).with_name("l_bracket_cloud.pcd")
    path.write_bytes(header.encode() + points.astype("<f4").tobytes())


if __name__ == "__main__":
    main()
