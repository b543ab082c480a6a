"""Unit quaternions theta = (w, x, y, z) for body orientations.

All functions are vectorised over a leading axis: theta has shape (..., 4).
The rotation R(theta) maps body-frame vectors to the lab frame, r = R(theta) r_ref.
"""

import numpy as np

__all__ = ["product", "rotation_matrix", "from_axis_angle", "normalise", "random_unit", "IDENTITY"]

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
#: A quaternion whose norm differs from 1 by more than this cannot be a unit quaternion that was
#: merely rounded: it is rejected as input (text configurations carry ~15 digits at best).
NORM_TOLERANCE = 1e-3


def product(p, q):
    """Hamilton product of two quaternions.

    Parameters
    ----------
    p, q : array_like, shape (..., 4)
        Quaternions (w, x, y, z); the leading axes broadcast.

    Returns
    -------
    ndarray, shape (..., 4)
        p (x) q.
    """
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, pv = p[..., :1], p[..., 1:]
    qw, qv = q[..., :1], q[..., 1:]
    w = pw * qw - np.sum(pv * qv, axis=-1, keepdims=True)
    v = pw * qv + qw * pv + np.cross(pv, qv)
    return np.concatenate([w, v], axis=-1)


def rotation_matrix(theta):
    """Rotation matrices of unit quaternions.

    Parameters
    ----------
    theta : array_like, shape (..., 4)
        Unit quaternions (w, x, y, z).

    Returns
    -------
    ndarray, shape (..., 3, 3)
        R(theta), mapping body-frame vectors to the lab frame.
    """
    t = np.asarray(theta, dtype=float)
    w, x, y, z = t[..., 0], t[..., 1], t[..., 2], t[..., 3]
    R = np.empty(t.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def from_axis_angle(axis, angle):
    """Unit quaternion of a rotation about an axis.

    Parameters
    ----------
    axis : array_like, shape (..., 3)
        Rotation axis (any non-zero length; normalised here).
    angle : array_like, shape (...)
        Rotation angle in radians.

    Returns
    -------
    ndarray, shape (..., 4)
    """
    axis = np.asarray(axis, dtype=float)
    n = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * n], axis=-1)


def normalise(theta):
    """Scale quaternions to unit norm, sign fixed so that w >= 0.

    theta and -theta are one rotation; the sign makes the representation unique.

    Parameters
    ----------
    theta : array_like, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 4)
    """
    t = np.asarray(theta, dtype=float)
    t = t / np.linalg.norm(t, axis=-1, keepdims=True)
    return np.where(t[..., :1] < 0, -t, t)


def random_unit(rng, n):
    """Uniformly distributed random rotations (Shoemake 1992).

    Parameters
    ----------
    rng : numpy.random.Generator
    n : int
        Number of rotations.

    Returns
    -------
    ndarray, shape (n, 4)
        Unit quaternions with w >= 0.
    """
    u1, u2, u3 = rng.random((3, n))
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    t = np.stack(
        [
            a * np.sin(2 * np.pi * u2),
            a * np.cos(2 * np.pi * u2),
            b * np.sin(2 * np.pi * u3),
            b * np.cos(2 * np.pi * u3),
        ],
        axis=-1,
    )
    return normalise(t)
