"""Motion models.

The human model of the paper (features, fit, files), the model of robot joint
trajectories, synthesis by coefficients, key poses and transitions, limit-aware synthesis
(constraints and the QP) and the model figures.
"""
