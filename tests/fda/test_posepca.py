from __future__ import annotations

import numpy as np
import pytest

from fpca_robot.errors import FitError
from fpca_robot.fda.posepca import PosePCA


def _data(n: int = 400, d: int = 12, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    scales = np.geomspace(10.0, 0.01, d)
    basis = np.linalg.qr(rng.normal(size=(d, d)))[0]
    return (rng.normal(size=(n, d)) * scales) @ basis.T + rng.normal(size=d)


def test_matches_svd_and_is_orthonormal() -> None:
    x = _data()
    pca = PosePCA(n_components=5).fit(x)
    centred = x - x.mean(axis=0)
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    assert np.allclose(pca.eigenvalues_, s ** 2 / x.shape[0], rtol=1e-10)
    u = pca.components_
    assert u.shape == (12, 5)
    assert np.allclose(u.T @ u, np.eye(5), atol=1e-12)
    cos = np.abs(np.sum(u * vt[:5].T, axis=0))
    assert np.all(cos > 1 - 1e-10)
    assert np.isclose(pca.energy_, (s[:5] ** 2).sum() / (s ** 2).sum())


def test_energy_selection_is_the_smallest_count_reaching_it() -> None:
    x = _data()
    pca = PosePCA(n_components=None, energy=0.99).fit(x)
    cum = np.cumsum(pca.energy_ratio_)
    d = pca.n_components_
    assert cum[d - 1] >= 0.99 - 1e-12
    assert d == 1 or cum[d - 2] < 0.99


def test_round_trip_full_rank_is_exact_and_truncation_loses_energy() -> None:
    x = _data(d=6)
    full = PosePCA(n_components=6).fit(x)
    assert np.allclose(full.inverse_transform(full.transform(x)), x, atol=1e-10)
    part = PosePCA(n_components=2).fit(x)
    rec = part.inverse_transform(part.transform(x))
    lost = np.sum((x - rec) ** 2) / np.sum((x - x.mean(0)) ** 2)
    assert np.isclose(lost, 1 - part.energy_, rtol=1e-8)


def test_signs_are_deterministic_and_from_arrays_round_trips() -> None:
    x = _data()
    a = PosePCA(n_components=4).fit(x)
    b = PosePCA(n_components=4).fit(-x + 0.0)
    piv = np.argmax(np.abs(a.components_), axis=0)
    assert np.all(a.components_[piv, range(4)] > 0)
    assert np.all(b.components_[np.argmax(np.abs(b.components_), axis=0), range(4)] > 0)
    c = PosePCA.from_arrays(**a.to_dict())
    assert np.array_equal(c.transform(x), a.transform(x))
    assert c.energy_ == pytest.approx(a.energy_)


def test_bad_input_raises() -> None:
    with pytest.raises(FitError, match="exceed"):
        PosePCA(n_components=20).fit(_data(d=12))
    with pytest.raises(FitError, match="NaN"):
        PosePCA(n_components=2).fit(np.array([[0.0, np.nan], [1.0, 2.0], [3.0, 4.0]]))
    with pytest.raises(FitError):
        PosePCA(n_components=0)
    with pytest.raises(FitError):
        PosePCA(n_components=None, energy=1.5)
    with pytest.raises(FitError):
        PosePCA(n_components=2).fit(np.zeros((1, 3)))
