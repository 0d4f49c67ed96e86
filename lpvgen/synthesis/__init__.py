"""From a spec to vertex controllers.

Sampling, polytope, weights, augmented plant, LMIs, reconstruction, the LPV controller, the solver
chain, the exact-grid check.
"""
