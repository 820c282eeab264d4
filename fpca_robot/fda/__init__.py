"""Functional data analysis.

Bases (Fourier, B-spline), dynamic time warping, resampling, pose PCA and the multivariate
functional PCA estimator. The maths knows nothing of motions or robots: it takes curves as
arrays.
"""
