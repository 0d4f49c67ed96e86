"""Fixed-point (Q31 / Q15) implementation of the scheduled controller, for MCUs without an FPU.

Signal bounds and error bounds live in :mod:`lpvgen.codegen.fixedpoint.bounds`; the integer-exact reference
arithmetic and the formats are in the other modules of this package.
"""
