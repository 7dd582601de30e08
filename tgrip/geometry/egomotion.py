"""Ego-motion between frames and FIERY-style ego-motion channels (pure numpy).

Poses are ``ego2global`` 4x4 matrices (nuScenes LIDAR_TOP ego pose). The transform taking points
of ego frame t into the present ego frame is ``ego_t2ego_present = inv(ego2global_present) @
ego2global_t``.

Pose vectors are (tx, ty, tz, rx, ry, rz): metres and radians, with the rotation decomposed as

    R = Rx(rx) @ Ry(ry) @ Rz(rz)

(rotate about z first, then y, then x, all about the fixed axes), so
``rx = atan2(-R[1,2], R[2,2])``, ``ry = atan2(R[0,2], sqrt(R[1,2]^2 + R[2,2]^2))``,
``rz = atan2(-R[0,1], R[0,0])``. For a yaw-only motion rz is the yaw and rx = ry = 0. This is the
decomposition FIERY and TGRIP use for their 6 ego-motion input channels (docs/authors_model.md §2).
"""
import numpy as np

from .transforms import inverse_rigid, make_rigid

__all__ = [
    'ego_to_present', 'relative_transform', 'future_egomotion', 'mat_to_pose_vec',
    'pose_vec_to_mat'
]


def relative_transform(src2global, dst2global):
    """``src2dst = inv(dst2global) @ src2global`` for rigid (..., 4, 4) poses."""
    return inverse_rigid(dst2global) @ np.asarray(src2global, dtype=np.float64)


def ego_to_present(ego2global_t, ego2global_present):
    """Transform(s) ego(t) -> ego(present).

    Args:
        ego2global_t (array-like): (..., 4, 4) pose(s) of frame(s) t.
        ego2global_present (array-like): (4, 4) pose of the present frame.

    Returns:
        np.ndarray: (..., 4, 4) ``ego_t2ego_present``; identity for t = present.
    """
    return relative_transform(ego2global_t, ego2global_present)


def future_egomotion(ego2globals):
    """Per-frame motion ego(k) -> ego(k+1) of a sequence; identity for the last frame.

    Args:
        ego2globals (array-like): (T, 4, 4) consecutive poses.

    Returns:
        np.ndarray: (T, 4, 4) ``inv(E_{k+1}) @ E_k`` for k < T-1, identity at k = T-1.
    """
    poses = np.asarray(ego2globals, dtype=np.float64)
    out = np.tile(np.eye(4), (poses.shape[0], 1, 1))
    if poses.shape[0] > 1:
        out[:-1] = relative_transform(poses[:-1], poses[1:])
    return out


def mat_to_pose_vec(mat):
    """4x4 rigid transform(s) -> (tx, ty, tz, rx, ry, rz) with R = Rx(rx) Ry(ry) Rz(rz).

    Args:
        mat (array-like): (..., 4, 4).

    Returns:
        np.ndarray: (..., 6) float64, metres and radians.
    """
    m = np.asarray(mat, dtype=np.float64)
    r = m[..., :3, :3]
    rx = np.arctan2(-r[..., 1, 2], r[..., 2, 2])
    ry = np.arctan2(r[..., 0, 2], np.hypot(r[..., 1, 2], r[..., 2, 2]))
    rz = np.arctan2(-r[..., 0, 1], r[..., 0, 0])
    return np.concatenate([m[..., :3, 3], np.stack([rx, ry, rz], axis=-1)], axis=-1)


def pose_vec_to_mat(vec):
    """Inverse of :func:`mat_to_pose_vec`: (..., 6) -> (..., 4, 4)."""
    v = np.asarray(vec, dtype=np.float64)
    cx, cy, cz = np.cos(v[..., 3]), np.cos(v[..., 4]), np.cos(v[..., 5])
    sx, sy, sz = np.sin(v[..., 3]), np.sin(v[..., 4]), np.sin(v[..., 5])
    # Rx @ Ry @ Rz written out.
    rot = np.stack([
        cy * cz, -cy * sz, sy,
        sx * sy * cz + cx * sz, -sx * sy * sz + cx * cz, -sx * cy,
        -cx * sy * cz + sx * sz, cx * sy * sz + sx * cz, cx * cy
    ], axis=-1).reshape(v.shape[:-1] + (3, 3))
    return make_rigid(rot, v[..., :3])
