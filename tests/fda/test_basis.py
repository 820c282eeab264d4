"""Fourier and B-spline bases: evaluation, exact Gram and penalty matrices, fits, files."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import simpson

from fpca_robot.errors import FitError, ModelFileError
from fpca_robot.fda.basis import Basis, BSplineBasis, FourierBasis

BASES = [
    pytest.param(FourierBasis(7), id="fourier-periodic"),
    pytest.param(FourierBasis(9, period=1.7, domain=(0.3, 1.4)), id="fourier-aperiodic"),
    pytest.param(FourierBasis(5, period=2.0, domain=(-1.0, 1.0)), id="fourier-offset"),
    pytest.param(BSplineBasis(8), id="bspline-cubic"),
    pytest.param(BSplineBasis(7, order=3, domain=(0.0, 2.0)), id="bspline-quadratic"),
    pytest.param(BSplineBasis(9, order=5, domain=(-1.0, 0.5),
                              knots=[-1.0, -0.8, -0.2, 0.1, 0.3, 0.5]), id="bspline-knots"),
]


def _quadrature(basis: Basis, derivative: int, n_sub: int = 400) -> np.ndarray:
    """Dense composite Gauss-Legendre: independent of the basis' own rule."""
    lo, hi = basis.domain
    nodes, weights = np.polynomial.legendre.leggauss(10)
    edges = np.linspace(lo, hi, n_sub + 1)
    if isinstance(basis, BSplineBasis):  # pieces must not straddle a knot
        edges = np.unique(np.concatenate([edges, basis.knots]))
    half = 0.5 * np.diff(edges)
    pts = (0.5 * (edges[:-1] + edges[1:]))[:, None] + half[:, None] * nodes
    wts = (half[:, None] * weights).ravel()
    phi = basis.evaluate(pts.ravel(), derivative)
    return (phi * wts[:, None]).T @ phi


@pytest.mark.parametrize("basis", BASES)
def test_gram_matches_quadrature(basis: Basis) -> None:
    gram = basis.gram()
    assert gram.shape == (basis.n_basis, basis.n_basis)
    np.testing.assert_allclose(gram, _quadrature(basis, 0), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(gram, gram.T)
    assert np.all(np.linalg.eigvalsh(gram) > 0)


def test_periodic_fourier_is_orthonormal() -> None:
    np.testing.assert_allclose(FourierBasis(21).gram(), np.eye(21), atol=1e-15)
    np.testing.assert_allclose(FourierBasis(5, period=3.0, domain=(1.0, 4.0)).gram(),
                               np.eye(5), atol=1e-15)
    assert FourierBasis(21).periodic
    assert not FourierBasis(5, period=2.0).periodic


@pytest.mark.parametrize("basis", BASES)
def test_derivatives_match_finite_differences(basis: Basis) -> None:
    lo, hi = basis.domain
    h = 1e-5 * (hi - lo)
    t = np.linspace(lo + 0.01 * (hi - lo), hi - 0.01 * (hi - lo), 37)
    if isinstance(basis, BSplineBasis):  # stay off the knots, where derivatives jump
        t = t[np.min(np.abs(t[:, None] - basis.knots[None, :]), axis=1) > 10 * h]
    for r in (1, 2):
        fd = (basis.evaluate(t + h, r - 1) - basis.evaluate(t - h, r - 1)) / (2 * h)
        scale = np.abs(basis.evaluate(t, r)).max()
        np.testing.assert_allclose(basis.evaluate(t, r), fd, rtol=0, atol=1e-6 * scale)


@pytest.mark.parametrize("basis", BASES)
@pytest.mark.parametrize("derivative", [1, 2])
def test_penalty_matches_finite_difference_quadrature(basis: Basis, derivative: int) -> None:
    """Penalty against derivatives taken by finite differences and Simpson's rule."""
    lo, hi = basis.domain
    t = np.linspace(lo, hi, 8001)
    h = t[1] - t[0]
    phi = basis.evaluate(t)
    for _ in range(derivative):
        phi = np.gradient(phi, h, axis=0, edge_order=2)
    integrand = phi[:, :, None] * phi[:, None, :]
    expected = simpson(integrand, x=t, axis=0)
    pen = basis.penalty(derivative)
    np.testing.assert_allclose(pen, expected, rtol=0, atol=2e-3 * np.abs(pen).max())
    np.testing.assert_allclose(pen, _quadrature(basis, derivative), rtol=0,
                               atol=1e-10 * np.abs(pen).max())


def test_penalty_of_fourier_is_diagonal_powers_of_frequency() -> None:
    basis = FourierBasis(7)
    w = 2 * np.pi * np.array([0, 1, 1, 2, 2, 3, 3])
    np.testing.assert_allclose(basis.penalty(2), np.diag(w ** 4), rtol=1e-13, atol=1e-9)


def test_bspline_penalty_vanishes_on_lines() -> None:
    basis = BSplineBasis(10)
    t = np.linspace(0, 1, 50)
    line = basis.fit(t, 3.0 * t - 1.0)
    assert abs(line @ basis.penalty(2) @ line) < 1e-10
    assert np.allclose(BSplineBasis(6, order=2).penalty(2), 0.0)


@pytest.mark.parametrize("basis", BASES)
def test_fit_reproduces_curves_in_the_span(basis: Basis) -> None:
    rng = np.random.default_rng(1)
    k = basis.n_basis
    t = np.linspace(*basis.domain, 3 * k)
    phi = basis.evaluate(t)
    c1 = rng.standard_normal(k)
    np.testing.assert_allclose(basis.fit(t, phi @ c1), c1, atol=1e-10)
    c2 = rng.standard_normal((4, k))
    got2 = basis.fit(t, phi @ c2.T)
    assert got2.shape == (4, k)
    np.testing.assert_allclose(got2, c2, atol=1e-10)
    c3 = rng.standard_normal((5, 3, k))
    x3 = np.einsum("sk,ndk->nsd", phi, c3)
    got3 = basis.fit(t, x3)
    assert got3.shape == (5, 3, k)
    np.testing.assert_allclose(got3, c3, atol=1e-10)
    # Exactly as many samples as functions still determines the curve.
    t_min = np.linspace(*basis.domain, k + 2)[1:-1] if k > 1 else np.array([0.5])
    np.testing.assert_allclose(basis.fit(t_min, basis.evaluate(t_min) @ c1), c1, atol=1e-8)


def test_fit_is_least_squares_and_vectorised_per_curve() -> None:
    basis = BSplineBasis(9)
    rng = np.random.default_rng(2)
    t = np.sort(rng.uniform(0, 1, 60))
    x = rng.standard_normal((6, 60, 2))
    coef = basis.fit(t, x)
    phi = basis.evaluate(t)
    for n in range(6):
        for j in range(2):
            ref = np.linalg.lstsq(phi, x[n, :, j], rcond=None)[0]
            np.testing.assert_allclose(coef[n, j], ref, atol=1e-12)


def test_smoothing_follows_the_penalized_normal_equations() -> None:
    basis = BSplineBasis(15)
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, 80)
    x = np.sin(2 * np.pi * t) + 0.1 * rng.standard_normal(80)
    lam = 1e-4
    phi = basis.evaluate(t)
    ref = np.linalg.solve(phi.T @ phi + lam * basis.penalty(2), phi.T @ x)
    smooth = basis.fit(t, x, smoothing=lam)
    np.testing.assert_allclose(smooth, ref, rtol=1e-10, atol=1e-12)
    rough = basis.fit(t, x)
    pen = basis.penalty(2)
    assert smooth @ pen @ smooth < 0.5 * (rough @ pen @ rough)


def test_periodic_fourier_curves_close_up() -> None:
    basis = FourierBasis(11)
    rng = np.random.default_rng(4)
    coef = rng.standard_normal((3, 11))
    for r in (0, 1, 2):
        ends = basis.evaluate([0.0, 1.0], r) @ coef.T
        np.testing.assert_allclose(ends[0], ends[1], atol=1e-9 * max(1.0, np.abs(ends).max()))


def test_matches_scikit_fda_bases() -> None:
    skb = pytest.importorskip("skfda.representation.basis")
    pairs = [
        (FourierBasis(9), skb.FourierBasis((0, 1), n_basis=9)),
        (FourierBasis(7, period=1.3, domain=(0.2, 1.1)),
         skb.FourierBasis((0.2, 1.1), n_basis=7, period=1.3)),
        (BSplineBasis(10), skb.BSplineBasis((0, 1), n_basis=10)),
        (BSplineBasis(7, order=3, knots=[0, 0.1, 0.5, 0.7, 0.9, 1.0]),
         skb.BSplineBasis(knots=[0, 0.1, 0.5, 0.7, 0.9, 1.0], order=3)),
    ]
    for mine, theirs in pairs:
        t = np.linspace(*mine.domain, 41)
        functions = skb.FDataBasis(theirs, np.eye(mine.n_basis))
        for r in (0, 1, 2):
            ref = functions.derivative(order=r)(t)[..., 0].T
            np.testing.assert_allclose(mine.evaluate(t, r), ref, rtol=0,
                                       atol=1e-11 * max(1.0, np.abs(ref).max()))
        np.testing.assert_allclose(mine.gram(), theirs.gram_matrix(), rtol=0, atol=1e-13)


@pytest.mark.parametrize("basis", BASES)
def test_dict_round_trip_through_npz(basis: Basis) -> None:
    buf = io.BytesIO()
    arrays: dict[str, Any] = {f"basis_{k}": v for k, v in basis.to_dict().items()}
    np.savez(buf, **arrays)
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as data:
        loaded = Basis.from_dict({k[6:]: data[k] for k in data.files})
    assert loaded == basis
    assert type(loaded) is type(basis)
    t = np.linspace(*basis.domain, 13)
    np.testing.assert_array_equal(loaded.evaluate(t), basis.evaluate(t))


def test_from_dict_rejects_foreign_descriptions() -> None:
    with pytest.raises(ModelFileError, match="kind"):
        Basis.from_dict({"n_basis": np.asarray(5)})
    with pytest.raises(ModelFileError, match="wavelet"):
        Basis.from_dict({"kind": np.asarray("wavelet")})
    good = FourierBasis(5).to_dict()
    with pytest.raises(ModelFileError, match="period"):
        Basis.from_dict({k: v for k, v in good.items() if k != "period"})
    with pytest.raises(ModelFileError, match="even"):
        Basis.from_dict({**good, "n_basis": np.asarray(4)})
    spline = BSplineBasis(8).to_dict()
    with pytest.raises(ModelFileError, match="knots"):
        Basis.from_dict({**spline, "knots": np.asarray([0.0, 0.5, 1.0])})


def test_equality() -> None:
    assert FourierBasis(5) == FourierBasis(5)
    assert FourierBasis(5) != FourierBasis(7)
    assert FourierBasis(5) != FourierBasis(5, period=2.0)
    assert BSplineBasis(8) != FourierBasis(7)
    assert BSplineBasis(8) == BSplineBasis(8, knots=np.linspace(0, 1, 6))
    assert hash(BSplineBasis(8)) == hash(BSplineBasis(8))


def test_fit_errors() -> None:
    basis = FourierBasis(21)
    t = np.linspace(0, 1, 20)
    with pytest.raises(FitError, match="20 samples cannot determine 21"):
        basis.fit(t, np.zeros(20))
    t = np.linspace(0, 1, 30)
    x = np.zeros((30, 2))
    x[7, 1] = np.nan
    with pytest.raises(FitError, match=r"index \(7, 1\) is nan"):
        basis.fit(t, x)
    with pytest.raises(FitError, match="shape"):
        basis.fit(t, np.zeros((29, 2)))
    with pytest.raises(FitError, match="shape"):
        basis.fit(t, np.zeros((2, 2, 30, 2)))
    t_bad = t.copy()
    t_bad[3] = np.inf
    with pytest.raises(FitError, match="sample time 3"):
        basis.fit(t_bad, np.zeros(30))
    with pytest.raises(FitError, match="repeated"):
        basis.fit(np.zeros(30), np.zeros(30))
    with pytest.raises(FitError, match="smoothing"):
        basis.fit(t, np.zeros(30), smoothing=-1.0)


def test_construction_errors() -> None:
    with pytest.raises(FitError, match="even"):
        FourierBasis(4)
    with pytest.raises(FitError, match="n_basis"):
        FourierBasis(0)
    with pytest.raises(FitError, match="period"):
        FourierBasis(5, period=0.0)
    with pytest.raises(FitError, match="domain"):
        FourierBasis(5, domain=(1.0, 1.0))
    with pytest.raises(FitError, match="below the order"):
        BSplineBasis(3)
    with pytest.raises(FitError, match="strictly increasing"):
        BSplineBasis(6, knots=[0.0, 0.5, 0.5, 1.0])
    with pytest.raises(FitError, match="domain ends"):
        BSplineBasis(6, knots=[0.0, 0.2, 0.5, 0.9])
    with pytest.raises(FitError, match="outside the B-spline domain"):
        BSplineBasis(6).evaluate([0.5, 1.5])
    with pytest.raises(FitError, match="derivative"):
        FourierBasis(5).evaluate([0.5], derivative=-1)


def test_gram_is_read_only() -> None:
    gram = BSplineBasis(6).gram()
    with pytest.raises(ValueError):
        gram[0, 0] = 1.0


@settings(max_examples=30, deadline=None)
@given(k=st.integers(1, 10), extra=st.integers(0, 20), spline=st.booleans(),
       seed=st.integers(0, 2**31 - 1))
def test_fit_recovers_any_coefficients(k: int, extra: int, spline: bool, seed: int) -> None:
    basis: Basis = BSplineBasis(k + 3) if spline else FourierBasis(2 * k - 1)
    n_s = basis.n_basis + extra
    t = (np.arange(n_s) + 0.5) / n_s
    coef = np.random.default_rng(seed).standard_normal(basis.n_basis)
    np.testing.assert_allclose(basis.fit(t, basis.evaluate(t) @ coef), coef, atol=1e-7)
