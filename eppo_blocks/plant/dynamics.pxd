# Augmenting declarations for the compiled kernel (design.md section 11): C math, and the rate
# function as an extension type whose state and stage derivatives are C arrays of doubles and
# whose evaluation is a C function (no float boxed, no Python call in an RK4 stage).
cimport cython
cimport eppo_blocks.kernel_math as math

cdef class PlantRates:
    cdef public double Ixz, sigma, CQ, DQ, xm, ym, lt, Cma, Cmb, kx, ky, kz, gravity, te
    cdef public double A_lon, A_lat, B_lon, B_lat, spray_rate, vh2_per_T, inv_tip, inv_omega
    cdef public double ct_term_per_T, two_kmu, k_mu2, qs_ht, CLa_ht, l_ht, qs_vf, CLa_vf, tolerance
    cdef public bint airspeed
    cdef public int iterations
    cdef object mass_constants, mass_model
    # held inputs and the terms that depend only on them (hold)
    cdef public double Tm, Tt, wn, we, wd, Qm, vh2, T_over_omega, stop, Qi_per_vi, DQ_k, inv_tip2
    cdef public double flap_0, flap_1, qsCL_ht, qsCL_vf, sigma_Tt, tail_yaw, ym_Tm, xm_Tm
    cdef public double a_lon, a_lat, b_lon, b_lat, dpayload_on
    cdef public bint spraying
    # the inflow's warm start and the last payload's mass properties
    cdef public double vi, Qm_a, mu2
    cdef public bint first
    cdef double mass_payload, mass_m, mass_Ixx, mass_Iyy, mass_Izz, mass_hm, mass_ht
    cdef double y[15]
    cdef double k[4][15]
    cdef double x[15]

    cpdef hold(self, u)
    cdef int evaluate(self, double* y, double* out) except -1
    cpdef list integrate(self, s, int n, double h, double flap)
