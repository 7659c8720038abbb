"""The specific force of an IMU mounted away from the centre of rotation (a lever arm).

The centre of rotation is at rest on the Earth (a moored ship's roll centre, a turntable's axis); the IMU
sits at ``r`` (m, body FRD axes) from it, so its position in NED is p(t) = C_nb(t)·r. On top of gravity its
accelerometers feel the kinematic part

    f_kin^b = C_bn·(p̈ + 2·ω_ie^n × ṗ + ω_ie^n × (ω_ie^n × p))

(m/s²; the last two terms are the Coriolis and centripetal accelerations of the Earth's rotation acting on
the motion about the centre), which is ω̇×r + ω×(ω×r) in body axes when the Earth's rate is neglected.
p̈ and ṗ are central differences of p on the sample grid (truncation (ω·dt)²/12 relative, 3e-6 for a
10-s sway at 100 Hz); a record row is the trapezoid mean of its two end samples, as for gravity.
"""

from __future__ import annotations

import numpy as np

from .geometry import quat_to_matrix


def specific_force(q: np.ndarray, r, dt: float, omega_ie_n) -> np.ndarray:
    """Mean kinematic specific force (m/s², body axes) over each interval (t_{k−1}, t_k].

    ``q``: scalar-last quaternions of C_nb at t_{−2} .. t_{n} (n + 3 rows) for the n rows of a record
    whose intervals end at t_0 .. t_{n−1}; ``r``: lever arm (3,), m, body FRD; ``omega_ie_n``: the
    Earth's rate in NED, rad/s. Returns (n, 3).
    """
    C = quat_to_matrix(q)  # (n+3, 3, 3)
    p = C @ np.asarray(r, dtype=float)  # NED position of the IMU from the centre
    acc = (p[2:] - 2.0 * p[1:-1] + p[:-2]) / (dt * dt)  # at t_{−1} .. t_{n−1}
    vel = (p[2:] - p[:-2]) / (2.0 * dt)
    w = np.asarray(omega_ie_n, dtype=float)
    a_n = acc + 2.0 * np.cross(w, vel) + np.cross(w, np.cross(w, p[1:-1]))
    a_b = np.einsum("kji,kj->ki", C[1:-1], a_n)  # C_bn·a_n = C_nbᵀ·a_n
    return 0.5 * (a_b[:-1] + a_b[1:])
