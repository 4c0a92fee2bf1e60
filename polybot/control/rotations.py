"""Rotation maths, pure functions on numpy arrays.

Conventions (everywhere in the project):
- quaternions are `w x y z` (MuJoCo's order), unit norm, and returned with `w >= 0`;
- Euler angles are extrinsic `xyz` (roll about base x, then pitch about base y, then yaw about
  base z), i.e. `R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`, as in the paper's `add_angles`;
- pinocchio stores quaternion coefficients `x y z w`: convert only through `quat_from_xyzw` /
  `quat_to_xyzw`, never by hand.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-12


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion with `w >= 0` (the same rotation)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q)
    return -q if q[0] < 0 else q


def quat_from_xyzw(q_xyzw: np.ndarray) -> np.ndarray:
    """pinocchio/scipy `x y z w` order → our `w x y z`."""
    x, y, z, w = np.asarray(q_xyzw, dtype=float)
    return quat_normalize(np.array([w, x, y, z]))


def quat_to_xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """Our `w x y z` → pinocchio/scipy `x y z w` order."""
    w, x, y, z = np.asarray(q_wxyz, dtype=float)
    return np.array([x, y, z, w])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product `a ⊗ b` (apply b, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion `w x y z`."""
    w, x, y, z = quat_normalize(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def mat_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternion `w x y z` (w >= 0) of a rotation matrix (Shepperd's method)."""
    m = np.asarray(m, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    return quat_normalize(np.array(q))


def axis_angle_to_quat(rotvec: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation vector (axis × angle, rad)."""
    rotvec = np.asarray(rotvec, dtype=float)
    angle = float(np.linalg.norm(rotvec))
    if angle < _EPS:
        return np.array([1.0, 0.5 * rotvec[0], 0.5 * rotvec[1], 0.5 * rotvec[2]]) / np.sqrt(
            1.0 + 0.25 * angle * angle
        )
    axis = rotvec / angle
    return quat_normalize(np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis]))


def quat_to_axis_angle(q: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) of a quaternion, angle in [0, π]."""
    q = quat_normalize(q)
    s = float(np.linalg.norm(q[1:]))
    if s < _EPS:
        return 2.0 * q[1:]
    return 2.0 * np.arctan2(s, q[0]) * q[1:] / s


def euler_to_quat(euler_xyz: np.ndarray) -> np.ndarray:
    """Extrinsic `xyz` Euler angles (rad) → quaternion `w x y z`."""
    rx, ry, rz = np.asarray(euler_xyz, dtype=float)
    qx = np.array([np.cos(rx / 2), np.sin(rx / 2), 0.0, 0.0])
    qy = np.array([np.cos(ry / 2), 0.0, np.sin(ry / 2), 0.0])
    qz = np.array([np.cos(rz / 2), 0.0, 0.0, np.sin(rz / 2)])
    return quat_normalize(quat_mul(qz, quat_mul(qy, qx)))


def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """Quaternion `w x y z` → extrinsic `xyz` Euler angles (rad); pitch in [-π/2, π/2]."""
    m = quat_to_mat(q)
    pitch = -np.arcsin(np.clip(m[2, 0], -1.0, 1.0))
    if abs(m[2, 0]) < 1.0 - 1e-9:
        roll = np.arctan2(m[2, 1], m[2, 2])
        yaw = np.arctan2(m[1, 0], m[0, 0])
    else:  # gimbal lock: put all of the remaining rotation into roll
        yaw = 0.0
        roll = np.arctan2(-m[1, 2], m[1, 1])
    return np.array([roll, pitch, yaw])


def add_angles(delta_euler: np.ndarray, source_euler: np.ndarray) -> np.ndarray:
    """The paper's `add_angles`: apply a delta rotation, in the base frame, to a source.

    Both are extrinsic `xyz` Euler angles; the result is `R(delta) @ R(source)` as Euler angles.
    """
    q = quat_mul(euler_to_quat(delta_euler), euler_to_quat(source_euler))
    return quat_to_euler(q)


def rotate_quat(delta_rotvec: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Apply a base-frame delta rotation (rotation vector, rad) to an orientation."""
    return quat_normalize(quat_mul(axis_angle_to_quat(delta_rotvec), q))


def quat_geodesic_distance(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Angle (rad, in [0, π]) of the rotation between unit quaternions: arccos(2⟨p,q⟩² − 1).

    The paper prints `cos⁻¹(⟨p,q⟩² − 1)`; the factor 2 is what makes it the geodesic
    distance (equal to the rotation angle of `p q⁻¹`). Works on arrays of shape (..., 4).
    """
    dot = np.sum(np.asarray(p) * np.asarray(q), axis=-1)
    return np.arccos(np.clip(2.0 * dot * dot - 1.0, -1.0, 1.0))


def quat_error_rotvec(q_target: np.ndarray, q_current: np.ndarray) -> np.ndarray:
    """Base-frame rotation vector taking `q_current` to `q_target` (shortest way)."""
    return quat_to_axis_angle(quat_mul(q_target, quat_conj(q_current)))
