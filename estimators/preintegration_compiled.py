"""The shared preintegration by a compiled per-sample pass (``estimators._preintegral_sums``).

The same summaries as ``preintegration.preintegrate`` (see there: ΔR, the bias Jacobian J, the
covariance, the Earth-rate matrix M, the levelling direction and its sensitivities), from one loop over
the samples in compiled code instead of the chunked numpy prefix products. Two quadratures differ, and
here they are the finer ones: the bias Jacobian uses each sample's exact J_r (the numpy path
expands it to second order and rotates the second-order term by its chunk's middle rotation), and
the levelling sensitivity ``dfdb`` integrates ∫ΔR per sample (the numpy path per chunk of ≈ √m
samples). Times in s, rates in rad/s, specific force in m/s², the body frame at each bin's start.

Not yet what the estimators call: the rows every report commits were made by the numpy path, and
moving them to this one re-computes them all (tests/test_preintegration_compiled.py holds the two
paths to each other and to gtsam).
"""

from __future__ import annotations

import numpy as np

from northbench.estimators._preintegral_sums import bin_sums
from northbench.estimators.preintegration import MAX_BIN_S, MIN_BIN_S, Bins
from northbench.scenarios.geometry import node_indices
from northbench.scenarios.record import ImuRecord


def preintegrate_compiled(
    record: ImuRecord,
    bin_s: float,
    *,
    gyro_noise_density=(0.0, 0.0, 0.0),
    accel_noise_density=(0.0, 0.0, 0.0),
    bias_hat=(0.0, 0.0, 0.0),
    levelling: bool = True,
) -> Bins:
    """``preintegrate(record, bin_s, ...)`` (rotation and levelling summaries, no planar ones) by the
    compiled pass. Arguments and units as there."""
    if not (MIN_BIN_S <= bin_s <= MAX_BIN_S):
        raise ValueError(f"bin length {bin_s} s outside [{MIN_BIN_S}, {MAX_BIN_S}] s")
    t = np.ascontiguousarray(record.time, dtype=float)
    n = t.size
    if n < 2 or n - 1 < max(1, int(round(bin_s * record.rate_hz))):
        raise ValueError(f"record of {record.duration:.3g} s is shorter than one bin of {bin_s} s")
    nodes = node_indices(n, record.rate_hz, bin_s).astype(np.int64)
    K = nodes.size - 1
    counts = np.diff(nodes)
    Dt = t[nodes[1:]] - t[nodes[:-1]]
    g_axes = np.asarray(record.gyro_axes, dtype=bool)
    a_axes = np.asarray(record.accel_axes, dtype=bool)
    b_hat = np.asarray(bias_hat, dtype=float)
    N2 = np.where(g_axes, np.asarray(gyro_noise_density, dtype=float) ** 2, 0.0)
    anisotropic = not np.all(N2 == N2[0])
    dR, Mt, JS, SQ, G = (np.zeros((K, 3, 3)) for _ in range(5))
    F = np.zeros((K, 3))
    ss = np.zeros(K)
    accel = np.ascontiguousarray(record.accel, dtype=float) if levelling else np.zeros((1, 3))
    bin_sums(
        np.ascontiguousarray(record.gyro, dtype=float), t, nodes, g_axes.view(np.uint8),
        np.where(g_axes, b_hat, 0.0), N2, accel, a_axes.view(np.uint8), anisotropic, levelling,
        dR, Mt, JS, SQ, F, G, ss,
    )
    dRT = np.swapaxes(dR, 1, 2)
    S_Q = SQ if anisotropic else N2[0] * Dt[:, None, None] * np.eye(3)
    up = dfdb = up_sigma = g_mag = None
    if levelling:
        mean_f = F / Dt[:, None]
        g_mag = np.linalg.norm(mean_f, axis=1)
        unit = np.where(g_mag > 0, g_mag, 1.0)
        up = mean_f / unit[:, None]
        dfdb = G / Dt[:, None, None]
        scatter = np.sqrt(ss / np.maximum(2 * 3 * (counts - 1), 1))
        vrw2 = np.mean(np.asarray(accel_noise_density, dtype=float)[a_axes] ** 2) if a_axes.any() else 0.0
        up_sigma = np.sqrt(np.maximum(vrw2 / Dt, scatter**2 / counts)) / unit
    return Bins(
        node_time=t[nodes],
        node_index=nodes,
        dt=Dt,
        dR=dR,
        J=-dRT @ JS,
        cov=dRT @ S_Q @ dR,
        M=np.swapaxes(Mt, 1, 2),
        up=up,
        dfdb=dfdb,
        up_sigma=up_sigma,
        t_mid=0.5 * (t[nodes[:-1]] + t[nodes[1:]]),
        dpsi=None,
        Z=None,
        C=None,
        S=None,
        bias_hat=b_hat,
        gyro_axes=tuple(bool(a) for a in g_axes),
        specific_force=g_mag,
    )
