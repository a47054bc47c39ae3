"""Host-side (NumPy) kinematics shared by the exports and the viewer: frames, air angles, Euler rates.

Frames (docs/design.md, Conventions): world x North, y West, z Up; body x forward, y port, z up; quaternions
(w, x, y, z) body -> world. Aerospace angles: roll + right wing down, pitch + nose up, heading
+ nose right. Everything broadcasts over leading axes (...).
"""

from __future__ import annotations

import numpy as np

#: Standard gravity [m/s^2] (along world -z).
STANDARD_GRAVITY = 9.80665


def rotation_matrix(q) -> np.ndarray:
    """Body -> world rotation matrices (..., 3, 3) of unit quaternions (..., 4) (w, x, y, z)."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = (q[..., i] for i in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def to_body(q, v) -> np.ndarray:
    """World-frame vectors v (..., 3) expressed in the body frame (..., 3) of attitude q (..., 4)."""
    return np.einsum("...ji,...j->...i", rotation_matrix(q), np.asarray(v, dtype=np.float64))


def euler(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Aerospace (roll, pitch, heading) [rad] of quaternions (..., 4); heading in (-pi, pi].

    The same convention as ``jaxflight.euler_from_quaternion`` (tested against it), in NumPy
    float64 for host-side use.
    """
    r = rotation_matrix(q)
    pitch = np.arcsin(np.clip(r[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    heading = np.arctan2(-r[..., 1, 0], r[..., 0, 0])
    return roll, pitch, heading


def air_angles(q, v_air) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body-axis angle of attack and sideslip of an air-relative velocity.

    Args:
      q: (..., 4) attitude; v_air: (..., 3) velocity relative to the air, world frame [m/s].
    Returns:
      alpha [rad] (+ flow from below: ``atan2(-w, u)`` with w the body-up component),
      beta [rad] (+ wind from the right: ``asin(v_right / V)``), speed V [m/s]; alpha and
      beta are 0 where V = 0.
    """
    vb = to_body(q, v_air)
    speed = np.linalg.norm(vb, axis=-1)
    safe = np.where(speed > 0, speed, 1.0)
    alpha = np.where(speed > 0, np.arctan2(-vb[..., 2], vb[..., 0]), 0.0)
    beta = np.where(speed > 0, np.arcsin(np.clip(-vb[..., 1] / safe, -1.0, 1.0)), 0.0)
    return alpha, beta, speed


def euler_rates(roll, pitch, omega_body) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rates of the aerospace Euler angles [rad/s] from body rates (..., 3) (p, q, r) about x fwd, y port, z up.

    In forward-right-down axes the rates are (p, -q, -r); then the usual kinematics
    ``phi' = p + (q sin phi + r cos phi) tan theta``, ``theta' = q cos phi - r sin phi``,
    ``psi' = (q sin phi + r cos phi) / cos theta`` (singular at pitch +-90 deg).
    """
    w = np.asarray(omega_body, dtype=np.float64)
    p, q, r = w[..., 0], -w[..., 1], -w[..., 2]
    sphi, cphi = np.sin(roll), np.cos(roll)
    ctheta = np.cos(pitch)
    ctheta = np.where(np.abs(ctheta) < 1e-9, 1e-9, ctheta)
    roll_rate = p + (q * sphi + r * cphi) * np.sin(pitch) / ctheta
    pitch_rate = q * cphi - r * sphi
    heading_rate = (q * sphi + r * cphi) / ctheta
    return roll_rate, pitch_rate, heading_rate


def specific_force_body(time, velocity, quaternion, gravity: float = STANDARD_GRAVITY) -> np.ndarray:
    """Specific force (what an accelerometer at the CG reads) along body axes [m/s^2], from a recording.

    Args:
      time: (T,) [s]; velocity: (..., T, 3) world [m/s]; quaternion: (..., T, 4).
    Returns:
      (..., T, 3): ``R^T (dv/dt + g e_z)`` with dv/dt by central differences (one-sided at the ends);
      (0, 0, g) in steady level flight. Zeros when T < 2.
    """
    v = np.asarray(velocity, dtype=np.float64)
    t = np.asarray(time, dtype=np.float64)
    if t.shape[0] < 2:
        return np.zeros_like(v)
    accel = np.gradient(v, t, axis=-2)
    accel[..., 2] += gravity
    return to_body(quaternion, accel)
