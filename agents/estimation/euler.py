"""Z-Y-X Euler-angle kinematics for the pose vector X = [x, y, z, phi, theta, psi].

The paper (section 6, eq. 17) writes the pose of the robot body frame ``B``
(origin at the robot's centre of mass ``P_c``) as ``X = [x, y, z, phi, theta,
psi]`` with ``psi, theta, phi`` the Z-Y-X Euler angles, so that

    R = Rz(psi) @ Ry(theta) @ Rx(phi)

maps body-frame vectors to the inertial frame. The body angular velocity is
``omega = E(phi, theta) @ [phi_dot, theta_dot, psi_dot]`` with

    E = [[1,       0,          -sin(theta)],
         [0,  cos(phi),  sin(phi) cos(theta)],
         [0, -sin(phi),  cos(phi) cos(theta)]],

and its derivative ``omega_dot = E @ eta_ddot + E_dot @ eta_dot`` follows
analytically. All functions are vectorised over a leading sample axis.
"""

from __future__ import annotations

import numpy as np

from cobot_envs.geometry import quat_to_matrices


def rotation_zyx(angles: np.ndarray) -> np.ndarray:
    """Rotation matrices R = Rz(psi) Ry(theta) Rx(phi).

    Args:
        angles: Euler angles ``[phi, theta, psi]`` in rad, shape ``(..., 3)``.

    Returns:
        Rotation matrices, shape ``(..., 3, 3)`` (body to inertial).
    """
    angles = np.asarray(angles, dtype=float)
    cf, sf = np.cos(angles[..., 0]), np.sin(angles[..., 0])
    ct, st = np.cos(angles[..., 1]), np.sin(angles[..., 1])
    cp, sp = np.cos(angles[..., 2]), np.sin(angles[..., 2])
    r = np.empty(angles.shape[:-1] + (3, 3))
    r[..., 0, 0] = cp * ct
    r[..., 0, 1] = cp * st * sf - sp * cf
    r[..., 0, 2] = cp * st * cf + sp * sf
    r[..., 1, 0] = sp * ct
    r[..., 1, 1] = sp * st * sf + cp * cf
    r[..., 1, 2] = sp * st * cf - cp * sf
    r[..., 2, 0] = -st
    r[..., 2, 1] = ct * sf
    r[..., 2, 2] = ct * cf
    return r


def body_rates_zyx(
    angles: np.ndarray, rates: np.ndarray, accels: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Body angular velocity and acceleration from Euler angles and their derivatives.

    Args:
        angles: ``[phi, theta, psi]``, shape ``(..., 3)``.
        rates: Their time derivatives, shape ``(..., 3)``.
        accels: Their second time derivatives, shape ``(..., 3)``.

    Returns:
        ``(omega, omega_dot)``, both in the body frame, shape ``(..., 3)``.
    """
    angles = np.asarray(angles, dtype=float)
    fd, td, pd = (np.asarray(rates, dtype=float)[..., i] for i in range(3))
    fdd, tdd, pdd = (np.asarray(accels, dtype=float)[..., i] for i in range(3))
    cf, sf = np.cos(angles[..., 0]), np.sin(angles[..., 0])
    ct, st = np.cos(angles[..., 1]), np.sin(angles[..., 1])
    omega = np.stack(
        [fd - pd * st, td * cf + pd * sf * ct, -td * sf + pd * cf * ct], axis=-1
    )
    # omega_dot = E eta_ddot + E_dot eta_dot
    omega_dot = np.stack(
        [
            fdd - pdd * st - pd * ct * td,
            tdd * cf + pdd * sf * ct - td * sf * fd + pd * (cf * ct * fd - sf * st * td),
            -tdd * sf + pdd * cf * ct - td * cf * fd + pd * (-sf * ct * fd - cf * st * td),
        ],
        axis=-1,
    )
    return omega, omega_dot


def rotation_to_euler_zyx(rotation: np.ndarray) -> np.ndarray:
    """Z-Y-X Euler angles ``[phi, theta, psi]`` of rotation matrices.

    Valid away from gimbal lock (``|theta| < pi/2``); no unwrapping is done,
    use :func:`unwrap_angles` on a time series.

    Args:
        rotation: Rotation matrices, shape ``(..., 3, 3)``.

    Returns:
        Euler angles, shape ``(..., 3)``.
    """
    r = np.asarray(rotation, dtype=float)
    phi = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    theta = -np.arcsin(np.clip(r[..., 2, 0], -1.0, 1.0))
    psi = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    return np.stack([phi, theta, psi], axis=-1)


def quaternion_to_euler_zyx(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """Z-Y-X Euler angles of unit quaternions in ``[x, y, z, w]`` order.

    Args:
        quaternion_xyzw: Quaternions, shape ``(..., 4)`` (normalised here).

    Returns:
        Euler angles ``[phi, theta, psi]``, shape ``(..., 3)``.
    """
    q = np.asarray(quaternion_xyzw, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    r = quat_to_matrices(q.reshape(-1, 4)).reshape(q.shape[:-1] + (3, 3))
    return rotation_to_euler_zyx(r)


def unwrap_angles(pose: np.ndarray) -> np.ndarray:
    """Unwrap the three Euler-angle columns (3:6) of a pose time series ``(N, 6)``."""
    pose = np.array(pose, dtype=float, copy=True)
    pose[:, 3:6] = np.unwrap(pose[:, 3:6], axis=0)
    return pose
