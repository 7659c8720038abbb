# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled recursions along the gyro chain (``chain``): each a plain loop over the bins of every chain.

- ``prefix``: Q_0 = I, Q_{k+1} = Q_k·A_k, for M chains of K factors;
- ``zeroth``: R_{k+1} = R_k·Exp(θ_k − Δt_k·R_kᵀ·ω_ie^n), the zeroth-order chain (the paper's eq. 14),
  each R_k from the one before it, so no fixed point is iterated;
- ``linear``: D_{k+1} = T_k·D_k, E_{k+1} = T_k·E_k + G_k (D_0 given, E_0 = 0), the linearised chain's
  sensitivities.

Exp is Rodrigues' formula with the series of ``scenarios.geometry.so3_exp`` below θ² = ``small_angle2``.
Matrices are 3×3 row-major; units rad, rad/s, s. No Python object is touched inside the loops.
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


cdef inline void _mul(const double* A, const double* B, double* C) noexcept nogil:
    """C = A·B (3×3, row-major; C must not alias A or B)."""
    cdef int i, j
    for i in range(3):
        for j in range(3):
            C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j]


cdef inline void _exp(double x, double y, double z, double small_angle2, double* R) noexcept nogil:
    """Exp of the rotation vector (x, y, z), as ``so3_exp`` computes it."""
    cdef double xx = x * x, yy = y * y, zz = z * z
    cdef double th2 = xx + yy + zz, th, a, b
    if th2 < small_angle2:
        a = 1.0 - th2 / 6.0
        b = 0.5 - th2 / 24.0
    else:
        th = sqrt(th2)
        a = sin(th) / th
        b = (1.0 - cos(th)) / (th * th)
    cdef double xy = b * x * y, xz = b * x * z, yz = b * y * z
    R[0] = 1.0 - b * (yy + zz)
    R[1] = xy - a * z
    R[2] = xz + a * y
    R[3] = xy + a * z
    R[4] = 1.0 - b * (xx + zz)
    R[5] = yz - a * x
    R[6] = xz - a * y
    R[7] = yz + a * x
    R[8] = 1.0 - b * (xx + yy)


def prefix(const double[:, :, :, ::1] A, double[:, :, :, ::1] Q):
    """Q[m, 0] = I, Q[m, k+1] = Q[m, k]·A[m, k] for A (M, K, 3, 3) into Q (M, K+1, 3, 3)."""
    cdef Py_ssize_t M = A.shape[0], K = A.shape[1], m, k
    cdef int i
    with nogil:
        for m in range(M):
            for i in range(9):
                Q[m, 0, i // 3, i % 3] = 1.0 if i % 4 == 0 else 0.0
            for k in range(K):
                _mul(&Q[m, k, 0, 0], &A[m, k, 0, 0], &Q[m, k + 1, 0, 0])


def zeroth(const double[:, :, ::1] R0, const double[:, :, ::1] theta, const double[::1] dt, const double[::1] omega, double small_angle2, double[:, :, :, ::1] Rs):
    """The zeroth-order chains of R0 (M, 3, 3) with rotation vectors θ (M, K, 3) over bins of length dt
    (K,) and the Earth rate ω_ie^n (3,) into Rs (M, K+1, 3, 3)."""
    cdef Py_ssize_t M = theta.shape[0], K = theta.shape[1], m, k
    cdef int i
    cdef double E[9]
    cdef double* P
    cdef double px, py, pz
    with nogil:
        for m in range(M):
            for i in range(9):
                Rs[m, 0, i // 3, i % 3] = R0[m, i // 3, i % 3]
            for k in range(K):
                P = &Rs[m, k, 0, 0]
                # φ = θ − Δt·Rᵀω
                px = theta[m, k, 0] - dt[k] * (P[0] * omega[0] + P[3] * omega[1] + P[6] * omega[2])
                py = theta[m, k, 1] - dt[k] * (P[1] * omega[0] + P[4] * omega[1] + P[7] * omega[2])
                pz = theta[m, k, 2] - dt[k] * (P[2] * omega[0] + P[5] * omega[1] + P[8] * omega[2])
                _exp(px, py, pz, small_angle2, E)
                _mul(P, E, &Rs[m, k + 1, 0, 0])


def linear(const double[:, :, :, ::1] T, const double[:, :, :, ::1] G, const double[:, :, ::1] D0, double[:, :, :, ::1] D, double[:, :, :, ::1] E):
    """D[m, 0] = D0[m], E[m, 0] = 0, D[m, k+1] = T[m, k]·D[m, k], E[m, k+1] = T[m, k]·E[m, k] + G[m, k]
    for T, G (M, K, 3, 3) into D, E (M, K+1, 3, 3)."""
    cdef Py_ssize_t M = T.shape[0], K = T.shape[1], m, k
    cdef int i
    with nogil:
        for m in range(M):
            for i in range(9):
                D[m, 0, i // 3, i % 3] = D0[m, i // 3, i % 3]
                E[m, 0, i // 3, i % 3] = 0.0
            for k in range(K):
                _mul(&T[m, k, 0, 0], &D[m, k, 0, 0], &D[m, k + 1, 0, 0])
                _mul(&T[m, k, 0, 0], &E[m, k, 0, 0], &E[m, k + 1, 0, 0])
                for i in range(9):
                    E[m, k + 1, i // 3, i % 3] += G[m, k, i // 3, i % 3]
