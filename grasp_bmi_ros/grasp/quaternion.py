"""Quaternion algebra that works on numbers and on bilinear-program polynomials alike.

Quaternions are (w, x, y, z), Hamilton convention. Every entry of R(q) is quadratic in q
(paper ref. [21]), which is what lets eq. 12b, 13, 18a and 21 be BMIs.
"""

import numpy as np


def rotation_matrix(q):
    """Return R(q) for a unit quaternion q = (w, x, y, z): entries quadratic in q."""
    w, x, y, z = q
    return np.array(
        [
            [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
        ],
        dtype=object,
    )


def hamilton_product(a, b):
    """Return a (x) b, bilinear in (a, b)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dtype=object,
    )
