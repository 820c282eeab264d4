"""Multivariate functional PCA: against scikit-fda and the eigen-equation, round trips, errors."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from fpca_robot.errors import FitError
from fpca_robot.fda.basis import Basis, BSplineBasis, FourierBasis
from fpca_robot.fda.fpca import FPCA


def _curves(n: int, d: int, k: int, seed: int = 0) -> np.ndarray:
    """Coefficients of N motion-like curves: a mean, a few strong modes and weak noise."""
    rng = np.random.default_rng(seed)
    mean = rng.standard_normal((d, k))
    modes = rng.standard_normal((5, d, k))
    scores = rng.standard_normal((n, 5)) * np.array([5.0, 3.0, 1.5, 0.8, 0.4])
    noise = 0.05 * rng.standard_normal((n, d, k))
    return mean + np.einsum("nm,mdk->ndk", scores, modes) + noise


def _normalise_signs(b: np.ndarray) -> np.ndarray:
    """Flip each row so its largest-magnitude entry is positive, shape (m, p)."""
    pivot = b[np.arange(b.shape[0]), np.argmax(np.abs(b), axis=1)]
    return b * np.where(pivot < 0, -1.0, 1.0)[:, None]


def _w_cosines(a: np.ndarray, b: np.ndarray, gram: np.ndarray) -> np.ndarray:
    """Cosines in L2 between matching eigenfunctions a[i] and b[i], shapes (m, d, K)."""
    inner = np.einsum("mdk,kl,mdl->m", a, gram, b)
    na = np.sqrt(np.einsum("mdk,kl,mdl->m", a, gram, a))
    nb = np.sqrt(np.einsum("mdk,kl,mdl->m", b, gram, b))
    return inner / (na * nb)


SKFDA_CASES = [
    pytest.param("fourier", 19, 15, 21, 0.0, id="fourier-paper-size"),
    pytest.param("bspline", 19, 15, 12, 0.0, id="bspline-paper-size"),
    pytest.param("bspline", 12, 1, 9, 0.0, id="bspline-scalar"),
    # scikit-fda integrates vector-valued penalties numerically (slow): smaller d here.
    pytest.param("fourier", 12, 3, 9, 1e-5, id="fourier-regularized"),
    pytest.param("bspline", 12, 2, 10, 1e-5, id="bspline-regularized"),
    pytest.param("bspline", 12, 1, 9, 1e-5, id="bspline-scalar-regularized"),
]


def _pair(kind: str, k: int) -> tuple[Basis, object]:
    skb = pytest.importorskip("skfda.representation.basis")
    if kind == "fourier":
        return FourierBasis(k), skb.FourierBasis((0, 1), n_basis=k)
    return BSplineBasis(k), skb.BSplineBasis((0, 1), n_basis=k)


@pytest.mark.parametrize("kind, n, d, k, regularization", SKFDA_CASES)
def test_acceptance_against_scikit_fda(kind: str, n: int, d: int, k: int,
                                       regularization: float) -> None:
    """Eigenvalues and eigenfunctions agree with scikit-fda's vector-valued FPCA.

    scikit-fda takes the vector-valued data as one ``FDataBasis`` on a
    ``VectorValuedBasis`` (coefficients of each dimension in turn, as our (N, d, K)
    layout flattened); its eigenvalues ``explained_variance_`` divide by ``N - 1``, ours
    by ``N`` (eq. 9).
    """
    skb = pytest.importorskip("skfda.representation.basis")
    dim_reduction = pytest.importorskip("skfda.preprocessing.dim_reduction")
    regularization_mod = pytest.importorskip("skfda.misc.regularization")
    operators = pytest.importorskip("skfda.misc.operators")
    mine, theirs = _pair(kind, k)
    coef = _curves(n, d, k, seed=k + d)
    m = min(n - 1, d * k)  # every nonzero eigenvalue of centred data
    ours = FPCA(n_components=m, regularization=regularization).fit(coef, mine)
    vector_basis = skb.VectorValuedBasis([theirs] * d) if d > 1 else theirs
    data = skb.FDataBasis(vector_basis, coef.reshape(n, d * k))
    reg = None
    if regularization:
        reg = regularization_mod.L2Regularization(operators.LinearDifferentialOperator(2),
                                                  regularization_parameter=regularization)
    ref = dim_reduction.FPCA(n_components=m, regularization=reg).fit(data)
    assert ours.eigenvalues_.shape == (m,)
    np.testing.assert_allclose(ours.eigenvalues_, ref.explained_variance_ * (n - 1) / n,
                               rtol=1e-8, atol=0)
    their_raw = ref.components_.coefficients.reshape(m, d, k)
    their_b = _normalise_signs(ref.components_.coefficients).reshape(m, d, k)
    metric = mine.gram() + regularization * mine.penalty(2)
    cos = _w_cosines(ours.components_coef_, their_b, metric)
    assert np.all(cos >= 1 - 1e-8), cos
    np.testing.assert_allclose(ours.mean_coef_, ref.mean_.coefficients.reshape(d, k),
                               atol=1e-12)
    their_scores = ref.transform(data) * np.sign(
        _w_cosines(ours.components_coef_, their_raw, metric))
    np.testing.assert_allclose(ours.scores_, their_scores, rtol=0,
                               atol=1e-8 * np.abs(their_scores).max())


@pytest.mark.parametrize("basis, n, d", [(FourierBasis(9, period=1.5), 10, 3),
                                         (BSplineBasis(8), 10, 3),
                                         (BSplineBasis(6), 30, 2)],
                         ids=["fourier-aperiodic", "bspline", "bspline-more-curves-than-dk"])
def test_solves_the_stacked_eigen_equation(basis: Basis, n: int, d: int) -> None:
    """``N^-1 C^T C W b = lambda b`` (eq. 9) with the block-diagonal Gram, solved by eig."""
    k = basis.n_basis
    coef = _curves(n, d, k, seed=3) + 0.3 * np.random.default_rng(4).standard_normal((n, d, k))
    m = min(n - 1, d * k)
    model = FPCA(n_components=m).fit(coef, basis)
    c = (coef - coef.mean(axis=0)).reshape(n, d * k)
    w = np.kron(np.eye(d), basis.gram())
    lhs = c.T @ c @ w / n
    vals = np.sort(np.real(scipy.linalg.eigvals(lhs)))[::-1][:m]
    np.testing.assert_allclose(model.eigenvalues_, vals, rtol=1e-9)
    b = model.components_coef_.reshape(m, d * k)
    np.testing.assert_allclose(lhs @ b.T, b.T * model.eigenvalues_, atol=1e-9 * vals[0])
    np.testing.assert_allclose(b @ w @ b.T, np.eye(m), atol=1e-10)
    np.testing.assert_allclose(model.transform(coef), model.scores_, atol=1e-9)
    assert np.all(np.diff(model.eigenvalues_) <= 0)


def _reference_spectrum(coef: np.ndarray, basis: Basis) -> np.ndarray:
    """Eigenvalues by a plain SVD of the centred, Cholesky-weighted data."""
    n, d, k = coef.shape
    chol = np.linalg.cholesky(basis.gram())
    y = ((coef - coef.mean(axis=0)).reshape(n * d, k) @ chol).reshape(n, d * k)
    return np.linalg.svd(y, compute_uv=False) ** 2 / n


@pytest.mark.parametrize("n, d, k", [(19, 15, 21), (40, 2, 7)], ids=["wide", "tall"])
def test_tiny_eigenvalues_keep_full_relative_accuracy(n: int, d: int, k: int) -> None:
    """Spectra spanning 1e-12 (beyond a cross-product eigensolver) still match the SVD."""
    basis = FourierBasis(k)
    rng = np.random.default_rng(15)
    rank = min(n - 1, d * k)
    raw = rng.standard_normal((n, rank))
    q, _ = np.linalg.qr(raw - raw.mean(axis=0))
    axes, _ = np.linalg.qr(rng.standard_normal((d * k, rank)))
    lam = np.logspace(0, -12, rank)
    coef = ((q * np.sqrt(n * lam)) @ axes.T).reshape(n, d, k) + rng.standard_normal((d, k))
    model = FPCA(n_components=rank).fit(coef, basis)
    np.testing.assert_allclose(model.eigenvalues_, lam, rtol=1e-6)
    np.testing.assert_allclose(model.eigenvalues_, _reference_spectrum(coef, basis)[:rank],
                               rtol=1e-8)
    b = model.components_coef_.reshape(rank, d * k)
    np.testing.assert_allclose(b @ b.T, np.eye(rank), atol=1e-9)


def test_repeated_curves_reduce_the_rank() -> None:
    basis = BSplineBasis(8)
    base = _curves(5, 3, 8, seed=16)
    coef = np.concatenate([base, base, base[:2]])
    model = FPCA().fit(coef, basis)
    assert model.eigenvalues_.shape == (4,)
    ref = _reference_spectrum(coef, basis)
    np.testing.assert_allclose(model.eigenvalues_, ref[:4], rtol=1e-9)
    assert ref[4] < 1e-25 * ref[0]
    tall = FPCA().fit(np.concatenate([base] * 8), BSplineBasis(8))
    np.testing.assert_allclose(tall.eigenvalues_, model_eigs(base, basis), rtol=1e-9)


def model_eigs(coef: np.ndarray, basis: Basis) -> np.ndarray:
    return FPCA().fit(coef, basis).eigenvalues_


def test_energy_and_beta_selection() -> None:
    """A designed spectrum 60/25/10/5 %: the smallest m with cumulative energy > beta."""
    n, d, k = 20, 2, 5
    rng = np.random.default_rng(5)
    raw = rng.standard_normal((n, 4))
    q, _ = np.linalg.qr(raw - raw.mean(axis=0))
    lam = np.array([0.6, 0.25, 0.09, 0.06])
    scores = q * np.sqrt(n * lam)
    coef = np.zeros((n, d * k))
    coef[:, [0, 3, 6, 8]] = scores
    coef = coef.reshape(n, d, k) + rng.standard_normal((d, k))
    basis = FourierBasis(k)
    model = FPCA().fit(coef, basis)
    np.testing.assert_allclose(model.eigenvalues_, lam, rtol=1e-10)
    np.testing.assert_allclose(model.explained_energy_ratio_, lam, rtol=1e-10)
    np.testing.assert_allclose(model.cumulative_energy_, np.cumsum(lam), rtol=1e-10)
    assert model.n_components_ == 4  # cumulative 0.6, 0.85, 0.94, 1: beta 0.95 needs all
    for beta, expected in [(0.5, 1), (0.6 + 1e-6, 2), (0.8, 2), (0.9, 3), (0.93, 3),
                           (0.94 + 1e-6, 4), (1.0, 4)]:
        assert FPCA(beta=beta).fit(coef, basis).n_components_ == expected, beta
    assert FPCA(n_components=3, beta=0.1).fit(coef, basis).n_components_ == 3
    assert model.components_coef_.shape == (4, d, k)
    assert model.scores_.shape == (n, 4)


def test_transform_and_inverse_round_trip() -> None:
    basis = BSplineBasis(10)
    n, d, k = 14, 4, 10
    coef = _curves(n, d, k, seed=7)
    model = FPCA(n_components=n - 1).fit(coef, basis)
    scores = model.transform(coef)
    np.testing.assert_allclose(scores, model.scores_, atol=1e-10)
    np.testing.assert_allclose(model.inverse_transform(scores), coef, atol=1e-10)
    np.testing.assert_allclose(model.transform(coef[3]), scores[3], atol=1e-10)
    new = np.random.default_rng(8).standard_normal((6, n - 1))
    np.testing.assert_allclose(model.transform(model.inverse_transform(new)), new, atol=1e-10)
    assert model.inverse_transform(new[0]).shape == (d, k)
    # Training scores: centred, uncorrelated, with variance lambda (N^-1).
    np.testing.assert_allclose(scores.mean(axis=0), 0, atol=1e-10)
    np.testing.assert_allclose(scores.T @ scores / n, np.diag(model.eigenvalues_),
                               atol=1e-9 * model.eigenvalues_[0])


def test_truncated_reconstruction_error_is_the_dropped_energy() -> None:
    basis = FourierBasis(11)
    n, d, k = 16, 3, 11
    coef = _curves(n, d, k, seed=9)
    full = FPCA(n_components=n - 1).fit(coef, basis)
    for m in (1, 3, 5):
        model = FPCA(n_components=m).fit(coef, basis)
        resid = (model.inverse_transform(model.scores_) - coef).reshape(n * d, k)
        err = np.einsum("ik,kl,il->", resid, basis.gram(), resid) / n
        np.testing.assert_allclose(err, full.eigenvalues_[m:].sum(), rtol=1e-9)


def test_evaluation_of_mean_and_components() -> None:
    basis = FourierBasis(7)
    n, d, k = 8, 2, 7
    coef = _curves(n, d, k, seed=10)
    model = FPCA(n_components=3).fit(coef, basis)
    t = np.linspace(0, 1, 25)
    mean = model.evaluate_mean(t)
    assert mean.shape == (25, d)
    np.testing.assert_allclose(mean, (basis.evaluate(t) @ coef.mean(axis=0).T), atol=1e-12)
    comps = model.evaluate_components(t, derivative=1)
    assert comps.shape == (3, 25, d)
    np.testing.assert_allclose(comps[1, :, 0], basis.evaluate(t, 1) @ model.components_coef_[1, 0])
    # Curves rebuilt from scores in function space equal the training curves.
    curves = mean + np.einsum("nm,msd->nsd", model.scores_, model.evaluate_components(t))
    np.testing.assert_allclose(curves, np.einsum("sk,ndk->nsd", basis.evaluate(t),
                                                 model.inverse_transform(model.scores_)))


def test_fit_samples_equals_fit_of_basis_coefficients() -> None:
    basis = BSplineBasis(12)
    t = np.linspace(0, 1, 100)
    rng = np.random.default_rng(11)
    x = np.cumsum(rng.standard_normal((9, 100, 3)), axis=1) / 10
    a = FPCA(n_components=4).fit_samples(t, x, basis, smoothing=1e-6)
    b = FPCA(n_components=4).fit(basis.fit(t, x, smoothing=1e-6), basis)
    np.testing.assert_allclose(a.eigenvalues_, b.eigenvalues_, rtol=1e-12)
    np.testing.assert_allclose(a.components_coef_, b.components_coef_, atol=1e-12)
    np.testing.assert_allclose(FPCA(n_components=4).fit_transform(basis.fit(t, x), basis),
                               FPCA(n_components=4).fit_samples(t, x, basis).scores_)


def test_signs_are_deterministic() -> None:
    basis = FourierBasis(9)
    coef = _curves(12, 3, 9, seed=12)
    a = FPCA(n_components=5).fit(coef, basis)
    b = FPCA(n_components=5).fit(coef[::-1].copy(), basis)
    np.testing.assert_allclose(a.components_coef_, b.components_coef_, atol=1e-10)
    flat = a.components_coef_.reshape(5, -1)
    assert np.all(flat[np.arange(5), np.argmax(np.abs(flat), axis=1)] > 0)
    # Negated data have the same eigenfunctions (and negated scores).
    c = FPCA(n_components=5).fit(-coef, basis)
    np.testing.assert_allclose(c.components_coef_, a.components_coef_, atol=1e-10)
    np.testing.assert_allclose(c.scores_, -a.scores_, atol=1e-9)


def test_without_centering_the_mean_is_zero() -> None:
    basis = FourierBasis(5)
    coef = _curves(6, 2, 5, seed=13)
    model = FPCA(centering=False, n_components=6).fit(coef, basis)
    np.testing.assert_array_equal(model.mean_coef_, 0.0)
    c = coef.reshape(6, -1)
    vals = np.linalg.eigvalsh(c.T @ c / 6)[::-1][:6]
    np.testing.assert_allclose(model.eigenvalues_, vals, rtol=1e-9)
    np.testing.assert_allclose(model.inverse_transform(model.scores_), coef, atol=1e-10)


def test_two_curves_give_one_component() -> None:
    basis = FourierBasis(5)
    coef = _curves(2, 2, 5, seed=14)
    model = FPCA().fit(coef, basis)
    assert model.eigenvalues_.shape == (1,)
    assert model.n_components_ == 1
    np.testing.assert_allclose(model.inverse_transform(model.scores_), coef, atol=1e-12)


def test_errors() -> None:
    basis = FourierBasis(5)
    coef = _curves(4, 2, 5)
    with pytest.raises(FitError, match="0 curve"):
        FPCA().fit(np.zeros((0, 2, 5)), basis)
    with pytest.raises(FitError, match="1 curve"):
        FPCA().fit(coef[:1], basis)
    with pytest.raises(FitError, match="basis has 7"):
        FPCA().fit(coef, FourierBasis(7))
    with pytest.raises(FitError, match=r"expected \(N, d, K\)"):
        FPCA().fit(coef[0], basis)
    bad = coef.copy()
    bad[2, 1, 3] = np.nan
    with pytest.raises(FitError, match=r"index \(2, 1, 3\) is nan"):
        FPCA().fit(bad, basis)
    with pytest.raises(FitError, match="identical"):
        FPCA().fit(np.repeat(coef[:1], 3, axis=0), basis)
    with pytest.raises(FitError, match="exceeds the 3 nonzero"):
        FPCA(n_components=4).fit(coef, basis)
    with pytest.raises(FitError, match="beta"):
        FPCA(beta=1.5).fit(coef, basis)
    with pytest.raises(FitError, match="n_components"):
        FPCA(n_components=0).fit(coef, basis)
    with pytest.raises(FitError, match="regularization"):
        FPCA(regularization=-1.0).fit(coef, basis)
    with pytest.raises(FitError, match="not fitted"):
        FPCA().transform(coef)
    model = FPCA(n_components=2).fit(coef, basis)
    with pytest.raises(FitError, match="fitted on 2"):
        model.transform(np.zeros((3, 3, 5)))
    with pytest.raises(FitError, match=r"expected \(N, 2\)"):
        model.inverse_transform(np.zeros((3, 3)))
    with pytest.raises(FitError, match="score"):
        model.inverse_transform([np.inf, 0.0])
    with pytest.raises(FitError, match="samples have shape"):
        FPCA().fit_samples(np.linspace(0, 1, 10), np.zeros((10, 2)), basis)
    with pytest.raises(TypeError):
        FPCA(3)  # type: ignore[call-arg]


def test_repr_and_params() -> None:
    model = FPCA(n_components=2, beta=0.9)
    assert model.get_params() == {"n_components": 2, "beta": 0.9, "centering": True,
                                  "regularization": 0.0}
    assert "n_components=2" in repr(model)
