# Augmenting declarations for the compiled kernel (design.md section 11): C math (unused here; every kernel has one).
cimport eppo_blocks.kernel_math as math
