"""Unit conversions used at the edges (CLI, specs, reports). Inside the code: SI and radians."""

from __future__ import annotations

import numpy as np

DEG = np.pi / 180.0
HOUR = 3600.0
G0 = 9.80665  # standard gravity, m/s^2 (only for mg / µg conversions)


def deg_to_rad(x):
    return np.asarray(x, dtype=float) * DEG


def rad_to_deg(x):
    return np.asarray(x, dtype=float) / DEG


def deg_h_to_rad_s(x):
    """°/h → rad/s (gyro bias, bias instability)."""
    return np.asarray(x, dtype=float) * DEG / HOUR


def rad_s_to_deg_h(x):
    return np.asarray(x, dtype=float) / DEG * HOUR


def deg_rt_h_to_rad_rt_s(x):
    """Angle random walk °/√h → rad/√s."""
    return np.asarray(x, dtype=float) * DEG / np.sqrt(HOUR)


def rad_rt_s_to_deg_rt_h(x):
    return np.asarray(x, dtype=float) / DEG * np.sqrt(HOUR)


def deg_h_rt_h_to_rad_s_rt_s(x):
    """Rate random walk °/h/√h → rad/s/√s."""
    return np.asarray(x, dtype=float) * DEG / HOUR / np.sqrt(HOUR)


def m_s_rt_h_to_m_s2_rt_s(x):
    """Velocity random walk m/s/√h → m/s²/√s (= m/s/√s)."""
    return np.asarray(x, dtype=float) / np.sqrt(HOUR)


def mg_to_m_s2(x):
    return np.asarray(x, dtype=float) * 1e-3 * G0


def m_s2_to_mg(x):
    return np.asarray(x, dtype=float) / (1e-3 * G0)


def sample_sigma_to_density(sigma, rate_hz):
    """Per-sample white-noise σ at rate_hz → noise density (σ·√dt): N = σ_d·√dt."""
    return np.asarray(sigma, dtype=float) / np.sqrt(rate_hz)


def density_to_sample_sigma(density, rate_hz):
    return np.asarray(density, dtype=float) * np.sqrt(rate_hz)
