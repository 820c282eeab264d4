"""Validation of robot trajectories in the MuJoCo model.

The checks, their report, and the stance feet of a replayed trajectory.
"""
