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
    """Hamilton product p (x) q, shapes (..., 4) -> (..., 4)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, pv = p[..., :1], p[..., 1:]
    qw, qv = q[..., :1], q[..., 1:]
    w = pw * qw - np.sum(pv * qv, axis=-1, keepdims=True)
    v = pw * qv + qw * pv + np.cross(pv, qv)
    return np.concatenate([w, v], axis=-1)


def rotation_matrix(theta):
    """R(theta) for unit quaternions, shape (..., 4) -> (..., 3, 3)."""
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
    """Unit quaternion of a rotation by `angle` (rad) about `axis` (..., 3)."""
    axis = np.asarray(axis, dtype=float)
    n = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * n], axis=-1)


def normalise(theta):
    """theta / |theta| with the sign fixed so that w >= 0 (theta and -theta are one rotation)."""
    t = np.asarray(theta, dtype=float)
    t = t / np.linalg.norm(t, axis=-1, keepdims=True)
    return np.where(t[..., :1] < 0, -t, t)


def random_unit(rng, n):
    """n uniformly distributed rotations (Shoemake 1992), shape (n, 4)."""
    u1, u2, u3 = rng.random((3, n))
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    t = np.stack([a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2),
                  b * np.sin(2 * np.pi * u3), b * np.cos(2 * np.pi * u3)], axis=-1)
    return normalise(t)
