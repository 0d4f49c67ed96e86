"""SDP back ends.

Conic form straight to Clarabel, the dense interior-point method, CVXOPT's structured solvers, and
the SDP size estimate.
"""
