"""A hand-written gtsam gyrocompass, as a practitioner would write it: the yardstick of `northbench align`.

    python benchmarks/handwritten_gtsam.py LOG.csv --latitude DEG --arw DEG_RT_H --bias-sigma DEG_H

Per-sample AHRS preintegration (gtsam.PreintegratedAhrsMeasurements) over 1-s bins, one Rot3 per bin
node and a constant gyro bias, AHRSFactor with the Earth rate as omegaCoriolis, the accelerometer's
mean direction per bin as an AttitudeFactorRot3, a bias prior; batch Levenberg–Marquardt from four
initial headings, the lowest cost wins. Prints the initial heading (deg) and its 1σ. It shares no code
with the suite (numpy, pandas and gtsam only).
"""

import argparse

import gtsam
import numpy as np
import pandas as pd

OMEGA_IE = 7.292115e-5  # rad/s

ap = argparse.ArgumentParser()
ap.add_argument("log")
ap.add_argument("--latitude", type=float, required=True)
ap.add_argument("--arw", type=float, default=0.15, help="gyro ARW, deg/rt-h")
ap.add_argument("--vrw", type=float, default=0.07, help="accel VRW, m/s/rt-h")
ap.add_argument("--bias-sigma", type=float, default=1.0, help="gyro turn-on bias 1σ, deg/h")
ap.add_argument("--bin", type=float, default=1.0)
a = ap.parse_args()

d = pd.read_csv(a.log, comment="#")
t = d["time"].to_numpy()
w = d[["gyro_x", "gyro_y", "gyro_z"]].to_numpy()
f = d[["accel_x", "accel_y", "accel_z"]].to_numpy()
dt = np.diff(t, append=t[-1] + (t[-1] - t[-2]))
lat = np.radians(a.latitude)
omega_n = OMEGA_IE * np.array([np.cos(lat), 0.0, -np.sin(lat)])  # NED
N = np.radians(a.arw) / 60.0  # rad/s/√Hz
sigma_acc = a.vrw / 60.0 / np.sqrt(a.bin) / 9.81  # direction noise of a bin's mean specific force

p = gtsam.PreintegratedRotationParams()
p.setGyroscopeCovariance(N**2 * np.eye(3))
p.setOmegaCoriolis(omega_n)
edges = np.searchsorted(t, np.arange(t[0], t[-1], a.bin))
B = gtsam.symbol("b", 0)
graph = gtsam.NonlinearFactorGraph()
graph.add(gtsam.PriorFactorVector(B, np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, np.radians(a.bias_sigma) / 3600)))
for k, (i0, i1) in enumerate(zip(edges[:-1], edges[1:])):
    pim = gtsam.PreintegratedAhrsMeasurements(p, np.zeros(3))
    for i in range(i0, i1):
        pim.integrateMeasurement(w[i], dt[i])
    graph.add(gtsam.AHRSFactor(gtsam.symbol("r", k), gtsam.symbol("r", k + 1), B, pim))
    up = f[i0:i1].mean(axis=0)  # body-frame "up": at rest the specific force points up
    graph.add(gtsam.AttitudeFactorRot3(gtsam.symbol("r", k), gtsam.Unit3(np.array([0.0, 0.0, -1.0])), gtsam.noiseModel.Isotropic.Sigma(2, sigma_acc), gtsam.Unit3(up)))
K = len(edges) - 1
up0 = f[edges[0] : edges[1]].mean(axis=0)
roll, pitch = np.arctan2(-up0[1], -up0[2]), np.arctan2(up0[0], np.hypot(up0[1], up0[2]))
best = None
for psi in np.radians([0.0, 90.0, 180.0, 270.0]):
    v = gtsam.Values()
    R = gtsam.Rot3.Ypr(psi, pitch, roll)
    for k in range(K + 1):
        v.insert(gtsam.symbol("r", k), R)  # a start a practitioner would use: the levelled attitude
    v.insert(B, np.zeros(3))
    res = gtsam.LevenbergMarquardtOptimizer(graph, v, gtsam.LevenbergMarquardtParams()).optimize()
    if best is None or graph.error(res) < graph.error(best):
        best = res
C0 = best.atRot3(gtsam.symbol("r", 0))
cov = gtsam.Marginals(graph, best).marginalCovariance(gtsam.symbol("r", 0))
yaw = C0.yaw()
g = C0.matrix().T @ np.array([0.0, 0.0, 1.0])  # yaw change of a body-frame rotation error δ: (C·δ)_z
s = float(np.sqrt(max(g @ cov @ g, 0.0)))
print(f"initial heading {np.degrees(yaw) % 360:.3f} deg +- {np.degrees(s):.3f} deg")
