# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled per-sample sums of the shared preintegration: one pass over the samples of every bin.

Per bin k (samples nodes[k]+1 .. nodes[k+1]; ΔR_j the rotation from the bin start to after sample j,
θ_j = (ω_j − b̂)·dt_j with ω masked by the gyro axes, dt_j = t_j − t_{j−1}):

- ``dR``  ΔR, the product of Exp(θ_j) over the bin (quaternions, Hamilton, scalar last);
- ``JS``  Σ_j ΔR_{j−1}·J_l(θ_j)·dt_j = Σ_j ΔR_j·J_r(θ_j)·dt_j: the bias Jacobian is −ΔRᵀ·JS, and JS is
  also ∫ΔR dτ over the bin, exactly, for ω constant over each sample (J_l(θ) = ∫_0^1 Exp(sθ) ds);
- ``SQ``  Σ_j ΔR_j·diag(N²)·ΔR_jᵀ·dt_j (only when ``anisotropic``; else the caller's N²·Δt·I);
- levelling (with ``levelling``): ``F`` = Σ_j f0_j·dt_j with f0_j = ΔR_j·(f_j − θ_j×f_j/2), the specific
  force rotated to the bin start at mid-sample; ``G`` = Σ_j [f0_j·dt_j]× ∫_0^{τ_j} ΔR ds (τ_j the
  sample's midpoint: JS up to the sample, and its first half by (ΔR_{j−1} + ΔR_j)/2·dt_j/2); ``ss`` =
  Σ |d_j|² of the first differences d_j = (f_j + θ_j×f_j/2) − (f_{j−1} − θ_{j−1}×f_{j−1}/2) of
  consecutive samples with dt > 0.

Units: rad/s, s, m/s²; frames: body (gyro and accelerometer axes), bin start. No Python object is
touched inside the loop.
"""

from libc.math cimport cos, sin, sqrt


# The SHA-256 of this file's bytes as it was built, baked in by setup.py (empty in a build without it):
# ``kernels.load`` compares it with the .pyx installed beside the module and refuses a build that differs.
cdef extern from *:
    """
    #ifndef NB_SOURCE_DIGEST
    #define NB_SOURCE_DIGEST ""
    #endif
    """
    const char* NB_SOURCE_DIGEST

SOURCE_DIGEST = NB_SOURCE_DIGEST.decode("ascii")


cdef inline void _matrix(double x, double y, double z, double w, double* R) noexcept nogil:
    """Rotation matrix (row-major) of a unit quaternion, in the homogeneous form (exact for unit q)."""
    cdef double ww = w * w, xx = x * x, yy = y * y, zz = z * z
    R[0] = ww + xx - yy - zz
    R[1] = 2.0 * (x * y - w * z)
    R[2] = 2.0 * (x * z + w * y)
    R[3] = 2.0 * (x * y + w * z)
    R[4] = ww - xx + yy - zz
    R[5] = 2.0 * (y * z - w * x)
    R[6] = 2.0 * (x * z - w * y)
    R[7] = 2.0 * (y * z + w * x)
    R[8] = ww - xx - yy + zz


def bin_sums(
    const double[:, ::1] gyro,
    const double[::1] time,
    const long long[::1] nodes,
    const unsigned char[::1] gyro_axes,
    const double[::1] bias,
    const double[::1] N2,
    const double[:, ::1] accel,
    const unsigned char[::1] accel_axes,
    bint anisotropic,
    bint levelling,
    double[:, :, ::1] dR,
    double[:, :, ::1] JS,
    double[:, :, ::1] SQ,
    double[:, ::1] F,
    double[:, :, ::1] G,
    double[::1] ss,
):
    """Fill the per-bin sums above into the output arrays (K bins each)."""
    cdef Py_ssize_t K = nodes.shape[0] - 1
    cdef Py_ssize_t k, s, a, b
    cdef double px, py, pz, pw, qx, qy, qz, qw, nx, ny, nz, nw
    cdef double th[3]
    cdef double f[3]
    cdef double hf[3]
    cdef double minus[3]
    cdef double plus[3]
    cdef double prev_minus[3]
    cdef double f0[3]
    cdef double Rp[9]
    cdef double Rn[9]
    cdef double Jl[9]
    cdef double P[9]
    cdef double Sk[9]
    cdef double JSL[9]
    cdef double SQL[9]
    cdef double GL[9]
    cdef double FL[3]
    cdef double ssL
    cdef double x, c, sh, phi, ca, cb, dt, acc, d
    cdef bint prev_valid, valid
    with nogil:
        for k in range(K):
            px = 0.0; py = 0.0; pz = 0.0; pw = 1.0
            for a in range(9):
                Rp[a] = 0.0
                JSL[a] = 0.0
                SQL[a] = 0.0
                GL[a] = 0.0
            FL[0] = 0.0; FL[1] = 0.0; FL[2] = 0.0
            ssL = 0.0
            Rp[0] = 1.0; Rp[4] = 1.0; Rp[8] = 1.0
            prev_valid = False
            for s in range(nodes[k] + 1, nodes[k + 1] + 1):
                dt = time[s] - time[s - 1]
                for a in range(3):
                    th[a] = ((gyro[s, a] - bias[a]) * dt) if gyro_axes[a] else 0.0
                x = th[0] * th[0] + th[1] * th[1] + th[2] * th[2]
                # Exp: c = cos(φ/2), sh = sin(φ/2)/φ; J_l(θ) = I + ca·[θ]× + cb·[θ]×² with
                # ca = (1 − cos φ)/φ², cb = (φ − sin φ)/φ³; by their series below φ = 0.1 rad (exact to
                # 1e-19 there), the first three terms below φ = 0.01 rad (the next is under 1/4 ulp)
                if x < 1e-4:
                    c = (x / 384.0 - 0.125) * x + 1.0
                    sh = (x / 3840.0 - 1.0 / 48.0) * x + 0.5
                    ca = (x / 720.0 - 1.0 / 24.0) * x + 0.5
                    cb = (x / 5040.0 - 1.0 / 120.0) * x + 1.0 / 6.0
                elif x < 0.01:
                    c = (((x / 10321920.0 - 1.0 / 46080.0) * x + 1.0 / 384.0) * x - 0.125) * x + 1.0
                    sh = (((x / 185794560.0 - 1.0 / 645120.0) * x + 1.0 / 3840.0) * x - 1.0 / 48.0) * x + 0.5
                    ca = ((x / 40320.0 - 1.0 / 720.0) * x + 1.0 / 24.0) * (-x) + 0.5
                    cb = ((x / 362880.0 - 1.0 / 5040.0) * x + 1.0 / 120.0) * (-x) + 1.0 / 6.0
                else:
                    phi = sqrt(x)
                    c = cos(0.5 * phi)
                    sh = sin(0.5 * phi) / phi
                    ca = (1.0 - cos(phi)) / x
                    cb = (phi - sin(phi)) / (x * phi)
                qx = th[0] * sh; qy = th[1] * sh; qz = th[2] * sh; qw = c
                nx = pw * qx + px * qw + py * qz - pz * qy
                ny = pw * qy - px * qz + py * qw + pz * qx
                nz = pw * qz + px * qy - py * qx + pz * qw
                nw = pw * qw - px * qx - py * qy - pz * qz
                _matrix(nx, ny, nz, nw, Rn)
                # J_l(θ)·dt = dt·I + ca·dt·[θ]× + cb·dt·(θθᵀ − φ²·I)
                ca = ca * dt
                cb = cb * dt
                Jl[0] = dt + cb * (th[0] * th[0] - x)
                Jl[4] = dt + cb * (th[1] * th[1] - x)
                Jl[8] = dt + cb * (th[2] * th[2] - x)
                Jl[1] = -ca * th[2] + cb * th[0] * th[1]
                Jl[3] = ca * th[2] + cb * th[0] * th[1]
                Jl[2] = ca * th[1] + cb * th[0] * th[2]
                Jl[6] = -ca * th[1] + cb * th[0] * th[2]
                Jl[5] = -ca * th[0] + cb * th[1] * th[2]
                Jl[7] = ca * th[0] + cb * th[1] * th[2]
                if anisotropic:
                    for a in range(3):
                        for b in range(a, 3):
                            acc = (Rn[3 * a] * Rn[3 * b] * N2[0] + Rn[3 * a + 1] * Rn[3 * b + 1] * N2[1]
                                   + Rn[3 * a + 2] * Rn[3 * b + 2] * N2[2]) * dt
                            SQL[3 * a + b] += acc
                            if b != a:
                                SQL[3 * b + a] += acc
                if levelling:
                    for a in range(3):
                        f[a] = accel[s, a] if accel_axes[a] else 0.0
                    hf[0] = 0.5 * (th[1] * f[2] - th[2] * f[1])
                    hf[1] = 0.5 * (th[2] * f[0] - th[0] * f[2])
                    hf[2] = 0.5 * (th[0] * f[1] - th[1] * f[0])
                    for a in range(3):
                        minus[a] = f[a] - hf[a]
                        plus[a] = f[a] + hf[a]
                    for a in range(3):
                        f0[a] = (Rn[3 * a] * minus[0] + Rn[3 * a + 1] * minus[1] + Rn[3 * a + 2] * minus[2]) * dt
                        FL[a] += f0[a]
                    for a in range(9):  # ∫ΔR to the sample's midpoint: JS before this sample's term
                        P[a] = JSL[a] + 0.25 * (Rp[a] + Rn[a]) * dt
                    # [f0·dt]× (row-major)
                    Sk[0] = 0.0; Sk[1] = -f0[2]; Sk[2] = f0[1]
                    Sk[3] = f0[2]; Sk[4] = 0.0; Sk[5] = -f0[0]
                    Sk[6] = -f0[1]; Sk[7] = f0[0]; Sk[8] = 0.0
                    for a in range(3):
                        for b in range(3):
                            GL[3 * a + b] += Sk[3 * a] * P[b] + Sk[3 * a + 1] * P[3 + b] + Sk[3 * a + 2] * P[6 + b]
                    valid = dt > 0.0
                    if valid and prev_valid:
                        for a in range(3):
                            d = plus[a] - prev_minus[a]
                            ssL += d * d
                    prev_valid = valid
                    for a in range(3):
                        prev_minus[a] = minus[a]
                for a in range(3):
                    for b in range(3):
                        JSL[3 * a + b] += Rp[3 * a] * Jl[b] + Rp[3 * a + 1] * Jl[3 + b] + Rp[3 * a + 2] * Jl[6 + b]
                for a in range(9):
                    Rp[a] = Rn[a]
                px = nx; py = ny; pz = nz; pw = nw
            _matrix(px, py, pz, pw, &dR[k, 0, 0])
            for a in range(3):
                for b in range(3):
                    JS[k, a, b] = JSL[3 * a + b]
                    SQ[k, a, b] = SQL[3 * a + b]
                    G[k, a, b] = GL[3 * a + b]
                F[k, a] = FL[a]
            ss[k] = ssL
