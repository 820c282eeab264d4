"""Sweeps over the coefficient plane.

Grids, one point's synthesize-retarget-validate run, the parallel run and the map of the
checks.
"""
