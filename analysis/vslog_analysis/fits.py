"""Exponential fit of a decay to a persistent offset (paper section 4.2: "the sensor signals and
the control vector have an exponential decay, but there is a persistent offset").

Model, for k components sharing one time constant ``tau``::

    y_j(t) = c_j + a_j exp(-t / tau)

With ``tau`` fixed the model is linear in ``(c_j, a_j)``; the fit minimises the residual over
``tau`` alone (variable projection): a log-spaced grid, then a bounded Brent refinement. For an
ideal discrete loop ``e_{k+1} = (1 - lambda dt) e_k`` the decay is exactly exponential with
``tau = -dt / ln(1 - lambda dt)`` (0.983 s for lambda = 1, dt = 1/30 s), about ``1 / lambda``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ExpFit:
    """Result of :func:`fit_exponential`. ``tau_s`` is NaN when there is no decay to fit (too
    few points, a constant signal, or the best time constant at the search bound); ``reason``
    then says why."""

    tau_s: float
    offset: np.ndarray  # (k,) c_j: the persistent value the signal decays to
    amplitude: np.ndarray  # (k,) a_j: the decaying part at t = 0
    r2: float  # 1 - SSR / SST over all components
    n_points: int
    reason: str = ""

    @property
    def ok(self) -> bool:
        return bool(np.isfinite(self.tau_s))


def _ssr(t: np.ndarray, y: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """Residual sum of squares of the best ``(c, a)`` for each ``tau``; (G,)."""
    E = np.exp(-t[None, :] / taus[:, None])  # (G, T)
    Ec = E - E.mean(1, keepdims=True)
    yc = y - y.mean(0, keepdims=True)  # (T, k)
    var_e = np.einsum("gt,gt->g", Ec, Ec)
    cov = Ec @ yc  # (G, k)
    sst = np.einsum("tk,tk->", yc, yc)
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(var_e > 0, np.einsum("gk,gk->g", cov, cov) / var_e, 0.0)
    return sst - gain


def fit_exponential(t, y, *, tau_min: float | None = None, tau_max: float | None = None) -> ExpFit:
    """Fit ``y(t) = c + a exp(-t / tau)`` (shared ``tau``) to samples ``t`` (T,), ``y`` (T,) or (T, k).

    ``tau`` is searched in ``[tau_min, tau_max]`` (default: half the sample spacing to ten times
    the time span). Non-finite samples are dropped.
    """
    from scipy.optimize import minimize_scalar

    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    keep = np.isfinite(t) & np.isfinite(y).all(1)
    t, y = t[keep], y[keep]
    k = y.shape[1]
    nan_fit = lambda why: ExpFit(float("nan"), np.full(k, np.nan), np.full(k, np.nan), float("nan"), int(t.size), why)  # noqa: E731
    if t.size < 5:
        return nan_fit(f"{t.size} points: too few to fit")
    t = t - t[0]
    span = float(t[-1])
    if span <= 0:
        return nan_fit("no time span")
    yc = y - y.mean(0)
    sst = float(np.einsum("tk,tk->", yc, yc))
    if sst <= 1e-24 * max(1.0, float(np.abs(y).max()) ** 2) * y.size:
        return nan_fit("constant signal: nothing decays")
    step = float(np.median(np.diff(t)))
    lo = np.log(tau_min if tau_min else 0.5 * step)
    hi = np.log(tau_max if tau_max else 10.0 * span)
    grid = np.linspace(lo, hi, 97)
    ssr = _ssr(t, y, np.exp(grid))
    i = int(np.argmin(ssr))
    if i == grid.size - 1:
        return nan_fit("no exponential decay within the window (best time constant at the search bound)")
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    res = minimize_scalar(lambda g: float(_ssr(t, y, np.array([np.exp(g)]))[0]), bounds=(a, b), method="bounded",
                          options={"xatol": 1e-10})
    tau = float(np.exp(res.x))
    X = np.stack([np.ones_like(t), np.exp(-t / tau)], 1)
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    resid = y - X @ coef
    r2 = 1.0 - float(np.einsum("tk,tk->", resid, resid)) / sst
    return ExpFit(tau_s=tau, offset=coef[0], amplitude=coef[1], r2=r2, n_points=int(t.size))


def discrete_time_constant(lam: float, dt: float) -> float:
    """Time constant of the ideal sampled loop ``e_{k+1} = (1 - lambda dt) e_k``; ``1/lambda`` as
    ``dt -> 0``."""
    x = 1.0 - lam * dt
    return float(-dt / np.log(x)) if 0.0 < x < 1.0 else float("nan")
