"""ZMP preview control on the cart-table model (Kajita et al. 2003).

The centre of mass at a constant height ``z_c`` above the floor moves as a cart on a table:
per horizontal axis the state is ``x = (c, c', c'')``, the input the jerk ``u``, and the
zero-moment point ``p = c - z_c / g c''``. Discretised at ``dt``:

    x[k+1] = A x[k] + B u[k],   p[k] = C x[k],
    A = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]],  B = [dt^3/6, dt^2/2, dt],
    C = [1, 0, -z_c/g].

The servo controller (Katayama et al. 1985, as used by Kajita et al. 2003, "Biped walking
pattern generation by using preview control of zero-moment point", ICRA 2003) minimises
``sum Q_e e[k]^2 + R du[k]^2`` over an infinite horizon, with ``e = p - p_ref``, on the
system augmented by the tracking error's integral; its Riccati equation is solved by
:func:`scipy.linalg.solve_discrete_are`. The control is

    u[k] = -G_i sum_{i<=k} e[i] - G_x x[k] - sum_{j=1..N} G_p[j] p_ref[k+j],

the last term the preview of the next ``N`` reference samples.

Units: positions [m], times [s].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import solve_discrete_are

from fpca_robot.errors import RetargetError

__all__ = ["GRAVITY", "PreviewGains", "preview_com", "preview_gains"]

FloatArray = NDArray[np.float64]

GRAVITY = 9.81
"""Gravitational acceleration [m/s^2]."""


@dataclass(frozen=True, eq=False)
class PreviewGains:
    """The preview controller of one cart-table model.

    Attributes:
        dt: sample period [s].
        z_c: CoM height above the floor [m].
        a: state matrix, shape (3, 3).
        b: input vector, shape (3,).
        c: output (ZMP) row, shape (3,).
        g_i: gain on the integrated ZMP error.
        g_x: state feedback gains, shape (3,).
        g_p: preview gains on the next N reference samples, shape (N,).
    """

    dt: float
    z_c: float
    a: FloatArray
    b: FloatArray
    c: FloatArray
    g_i: float
    g_x: FloatArray
    g_p: FloatArray


def preview_gains(dt: float, z_c: float, preview_s: float, *, q_e: float = 1.0,
                  r: float = 1e-6, gravity: float = GRAVITY) -> PreviewGains:
    """Gains of the preview servo controller.

    Args:
        dt: sample period [s].
        z_c: CoM height [m].
        preview_s: preview horizon [s] (Kajita et al. use about 1.6 s).
        q_e: weight of the squared ZMP error.
        r: weight of the squared jerk increment.
        gravity: [m/s^2].

    Raises:
        RetargetError: a non-positive period, height or horizon.
    """
    if not (dt > 0 and z_c > 0 and preview_s > 0):
        raise RetargetError(f"preview control needs dt, z_c and preview_s > 0; got dt={dt}, "
                            f"z_c={z_c}, preview_s={preview_s}")
    a = np.array([[1.0, dt, dt * dt / 2.0], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    b = np.array([dt ** 3 / 6.0, dt * dt / 2.0, dt])
    c = np.array([1.0, 0.0, -z_c / gravity])
    # augmented system: state (sum of errors increment form) [e, dx]
    at = np.zeros((4, 4))
    at[0, 0] = 1.0
    at[0, 1:] = c @ a
    at[1:, 1:] = a
    bt = np.concatenate([[c @ b], b])[:, None]
    qt = np.zeros((4, 4))
    qt[0, 0] = q_e
    rt = np.array([[r]])
    p = solve_discrete_are(at, bt, qt, rt)
    inv = 1.0 / float(r + (bt.T @ p @ bt)[0, 0])
    k = inv * (bt.T @ p @ at)[0]
    g_i, g_x = float(k[0]), k[1:].copy()
    n = max(int(round(preview_s / dt)), 1)
    ac = at - bt @ k[None, :]
    it = np.array([1.0, 0.0, 0.0, 0.0])
    x = -ac.T @ p @ it
    g_p = np.zeros(n)
    g_p[0] = -g_i
    for j in range(1, n):
        g_p[j] = inv * float(bt[:, 0] @ x)
        x = ac.T @ x
    return PreviewGains(dt, z_c, a, b, c, g_i, g_x, g_p)


def preview_com(gains: PreviewGains, zmp_ref: ArrayLike,
                x0: ArrayLike | None = None) -> tuple[FloatArray, FloatArray]:
    """CoM path whose cart-table ZMP follows the reference, per horizontal axis.

    The reference is held at its last value past its end (the preview window).

    Args:
        gains: the controller.
        zmp_ref: ZMP reference [m], shape (T, D) (D axes, e.g. 2 for x and y).
        x0: initial CoM position [m], shape (D,); default the first reference.

    Returns:
        ``(com, zmp)``: CoM positions [m], shape (T, D), and the cart-table ZMP they
        produce, shape (T, D).
    """
    ref = np.asarray(zmp_ref, dtype=np.float64)
    if ref.ndim == 1:
        ref = ref[:, None]
    n_t, d = ref.shape
    n = gains.g_p.shape[0]
    padded = np.concatenate([ref, np.repeat(ref[-1:], n, axis=0)], axis=0)
    x = np.zeros((3, d))
    x[0] = ref[0] if x0 is None else np.asarray(x0, dtype=np.float64).reshape(d)
    err_sum = np.zeros(d)
    com = np.zeros((n_t, d))
    zmp = np.zeros((n_t, d))
    for k in range(n_t):
        com[k] = x[0]
        zmp[k] = gains.c @ x
        err_sum += zmp[k] - ref[k]
        u = -gains.g_i * err_sum - gains.g_x @ x - gains.g_p @ padded[k + 1:k + 1 + n]
        x = gains.a @ x + np.outer(gains.b, u)
    return com, zmp
