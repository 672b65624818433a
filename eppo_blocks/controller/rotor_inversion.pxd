# Augmenting declarations for the compiled kernel (design.md section 11): C math, and step 3's
# functions as cpdef with the C types of their annotations, so that their calls among themselves
# (the sweeps' torque and inflow, four times per step) are C calls; Python callers see the same
# functions. (An argument annotated ``int`` cannot be redeclared here: the counts are unannotated.)
cimport eppo_blocks.kernel_math as math

cpdef double _newton_inflow(double vi, double uh2, double w, double vh2, long steps) except? -1.0
cpdef tuple _torque(double Tm, double uh2, double w, tuple constants, vi, steps)
cpdef (double, double) cyclic_from_flapping(double a_d, double b_d, double p, double q, nominal, flap_matrix_inv)
