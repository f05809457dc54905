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

import math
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


#: Points of the log-spaced grid of time constants, and the refinement's tolerance (log tau).
GRID = 97
XATOL = 1e-10
#: Fits whose grid residuals are evaluated in one array (fits x grid x components doubles, on their shared basis).
_FITS_PER_CALL = 16


def _basis(t: np.ndarray, taus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The centred decays ``exp(-t / tau)`` (F, G, T) of ``t`` (F, T) at ``taus`` (F, G), and
    their sums of squares (F, G): what the residual of every fit with these times shares."""
    E = np.exp(-t[:, None, :] / taus[:, :, None])  # (F, G, T)
    Ec = E - E.mean(2, keepdims=True)
    return Ec, np.einsum("fgt,fgt->fg", Ec, Ec)


def _ssr_of(Ec: np.ndarray, var_e: np.ndarray, yc: np.ndarray, sst: np.ndarray) -> np.ndarray:
    """:func:`_ssr` from the basis of :func:`_basis` (broadcast over fits that share it)."""
    cov = Ec @ yc  # (F, G, k)
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(var_e > 0, np.einsum("fgk,fgk->fg", cov, cov) / var_e, 0.0)
    return sst[:, None] - gain


def _ssr(t: np.ndarray, yc: np.ndarray, sst: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """Residual sum of squares of the best ``(c, a)`` for each ``tau``: ``t`` (F, T) the times of
    F fits, ``yc`` (F, T, k) their centred samples, ``sst`` (F,) their sum of squares, ``taus``
    (F, G); returns (F, G). Each fit's row is computed on its own (no padding, no sum across fits)."""
    return _ssr_of(*_basis(t, taus), yc, sst)


def fit_exponential(t, y, *, tau_min: float | None = None, tau_max: float | None = None) -> ExpFit:
    """Fit ``y(t) = c + a exp(-t / tau)`` (shared ``tau``) to samples ``t`` (T,), ``y`` (T,) or (T, k).

    ``tau`` is searched in ``[tau_min, tau_max]`` (default: half the sample spacing to ten times
    the time span): the best of a log-spaced grid, refined by a bounded Brent search on
    ``log tau`` between its neighbours. Non-finite samples are dropped.
    """
    return fit_exponential_many([(t, y)], tau_min=tau_min, tau_max=tau_max)[0]


def fit_exponential_many(samples, *, tau_min: float | None = None, tau_max: float | None = None) -> list[ExpFit]:
    """:func:`fit_exponential` of each ``(t, y)`` of ``samples``, vectorised over the fits (the
    same arithmetic for one fit or many: a fit's result does not depend on the others)."""
    out: list[ExpFit | None] = [None] * len(samples)
    todo: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]] = []  # (i, t, y, yc, grid, sst)
    grids: dict[bytes, np.ndarray] = {}  # the grid of each distinct t (the fits of a sweep share a few)
    for i, (t, y) in enumerate(samples):
        t = np.asarray(t, dtype=float)
        y = np.asarray(y, dtype=float)
        if y.ndim == 1:
            y = y[:, None]
        keep = np.isfinite(t) & np.isfinite(y).all(1)
        t, y = t[keep], y[keep]
        k = y.shape[1]
        nan_fit = lambda why, t=t, k=k: ExpFit(float("nan"), np.full(k, np.nan), np.full(k, np.nan),  # noqa: E731
                                               float("nan"), int(t.size), why)
        if t.size < 5:
            out[i] = nan_fit(f"{t.size} points: too few to fit")
            continue
        t = t - t[0]
        span = float(t[-1])
        if span <= 0:
            out[i] = nan_fit("no time span")
            continue
        yc = y - y.mean(0)
        sst = float(np.einsum("tk,tk->", yc, yc))
        if sst <= 1e-24 * max(1.0, float(np.abs(y).max()) ** 2) * y.size:
            out[i] = nan_fit("constant signal: nothing decays")
            continue
        grid = grids.get(key := t.tobytes())
        if grid is None:
            step = float(np.median(np.diff(t)))
            grid = grids[key] = np.linspace(np.log(tau_min if tau_min else 0.5 * step),
                                            np.log(tau_max if tau_max else 10.0 * span), GRID)
        todo.append((i, t, y, yc, grid, sst))
    groups: dict[tuple[int, ...], list] = {}  # fits of one shape share the arrays (nothing padded)
    for item in todo:
        groups.setdefault(item[2].shape, []).append(item)
    for i, fit in _fit_shapes([_Shape.of(items) for items in groups.values()]):
        out[i] = fit
    return [f for f in out if f is not None]


@dataclass(frozen=True)
class _Shape:
    """The fits with samples of one shape ``(T, k)``, stacked, and the best of their grids."""

    items: list
    t: np.ndarray  # (F, T)
    y: np.ndarray  # (F, T, k)
    yc: np.ndarray
    grid: np.ndarray  # (F, G) log tau
    sst: np.ndarray  # (F,)
    best: np.ndarray  # (F,) index of the grid's least residual

    @classmethod
    def of(cls, items: list) -> _Shape:
        F = len(items)
        t = np.array([it[1] for it in items])
        yc = np.array([it[3] for it in items])
        grid = np.array([it[4] for it in items])
        sst = np.array([it[5] for it in items])
        # the grid: fits with the same times (and so the same grid) share the decays' basis, made once
        best = np.empty(F, dtype=np.int64)
        same: dict[bytes, list[int]] = {}
        for f, it in enumerate(items):
            same.setdefault(it[1].tobytes() + it[4].tobytes(), []).append(f)
        for fs in same.values():
            Ec, var_e = _basis(t[fs[:1]], np.exp(grid[fs[:1]]))  # (1, G, T): broadcast over the fits
            for j in range(0, len(fs), _FITS_PER_CALL):
                c = fs[j:j + _FITS_PER_CALL]
                best[c] = np.argmin(_ssr_of(Ec, var_e, yc[c], sst[c]), axis=1)
        return cls(items, t, np.array([it[2] for it in items]), yc, grid, sst, best)


def _fit_shapes(shapes: list[_Shape]) -> list[tuple[int, ExpFit]]:
    """The refinement of every fit at once (one Brent search over all of them, each shape's
    residuals on its own arrays), then each fit's linear part; each fit's arithmetic is its own
    (rows of arrays, a search that stops per fit)."""
    if not shapes:
        return []
    cuts = np.cumsum([0, *(len(sh.items) for sh in shapes)])
    parts = [slice(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    lo, hi = ([sh.grid[np.arange(len(sh.items)), np.clip(sh.best + d, 0, GRID - 1)] for sh in shapes] for d in (-1, 1))
    x = _bounded_brent(lambda g: np.concatenate([_ssr(sh.t, sh.yc, sh.sst, np.exp(g[part])[:, None])[:, 0]
                                                 for sh, part in zip(shapes, parts, strict=True)]),
                       np.concatenate(lo), np.concatenate(hi))
    results: list[tuple[int, ExpFit]] = []
    for sh, part in zip(shapes, parts, strict=True):
        t, y, yc, sst, best = sh.t, sh.y, sh.yc, sh.sst, sh.best
        T, k = y.shape[1:]
        tau = np.exp(x[part])
        # the linear part at tau: least squares of y on (1, exp(-t / tau)), centred
        E = np.exp(-t / tau[:, None])
        Em = E.mean(1)
        Ec = E - Em[:, None]
        amp = np.einsum("ft,ftk->fk", Ec, yc) / np.einsum("ft,ft->f", Ec, Ec)[:, None]
        off = y.mean(1) - amp * Em[:, None]
        resid = y - off[:, None, :] - amp[:, None, :] * E[:, :, None]
        r2 = 1.0 - np.einsum("ftk,ftk->f", resid, resid) / sst
        for f, (i, *_rest) in enumerate(sh.items):
            if best[f] == GRID - 1:
                results.append((i, ExpFit(float("nan"), np.full(k, np.nan), np.full(k, np.nan), float("nan"), T,
                                          "no exponential decay within the window (best time constant at the search "
                                          "bound)")))
            else:
                results.append((i, ExpFit(tau_s=float(tau[f]), offset=off[f], amplitude=amp[f], r2=float(r2[f]),
                                          n_points=T)))
    return results


def _bounded_brent(func, a: np.ndarray, b: np.ndarray, xatol: float = XATOL, maxfun: int = 500) -> np.ndarray:
    """Brent's bounded minimisation (golden sections and parabolic steps; the algorithm of
    ``scipy.optimize.fminbound``, step for step) of F functions at once: ``func`` maps F
    abscissae to F values; each fit's search is its own and stops on its own tolerance."""
    sqrt_eps, golden_mean = math.sqrt(2.2e-16), 0.5 * (3.0 - math.sqrt(5.0))
    a, b = a.astype(float), b.astype(float)
    fulc = a + golden_mean * (b - a)
    nfc, xf = fulc.copy(), fulc.copy()
    rat, e = np.zeros_like(a), np.zeros_like(a)
    fx = func(xf)
    ffulc, fnfc = fx.copy(), fx.copy()
    xm = 0.5 * (a + b)
    tol1 = sqrt_eps * np.abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    num = 1
    with np.errstate(divide="ignore", invalid="ignore"):
        while (on := np.abs(xf - xm) > (tol2 - 0.5 * (b - a))).any() and num < maxfun:
            para = np.abs(e) > tol1  # a parabolic fit is tried
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            p = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            p = np.where(q > 0.0, -p, p)
            q = np.abs(q)
            r = e
            e = np.where(para, rat, e)
            accept = para & (np.abs(p) < np.abs(0.5 * q * r)) & (p > q * (a - xf)) & (p < q * (b - xf))
            x_p = xf + (p + 0.0) / q
            near = ((x_p - a) < tol2) | ((b - x_p) < tol2)
            si = np.sign(xm - xf) + ((xm - xf) == 0)
            rat = np.where(accept, np.where(near, tol1 * si, (p + 0.0) / q), rat)
            golden = ~accept  # a golden-section step
            e = np.where(golden, np.where(xf >= xm, a - xf, b - xf), e)
            rat = np.where(golden, golden_mean * e, rat)
            si = np.sign(rat) + (rat == 0)
            x = xf + si * np.maximum(np.abs(rat), tol1)
            fu = func(x)
            num += 1
            better = fu <= fx
            a_n = np.where(better, np.where(x >= xf, xf, a), np.where(x < xf, x, a))
            b_n = np.where(better, np.where(x >= xf, b, xf), np.where(x < xf, b, x))
            c2 = ~better & ((fu <= fnfc) | (nfc == xf))
            c3 = ~better & ~c2 & ((fu <= ffulc) | (fulc == xf) | (fulc == nfc))
            fulc_n = np.where(better | c2, nfc, np.where(c3, x, fulc))
            ffulc_n = np.where(better | c2, fnfc, np.where(c3, fu, ffulc))
            nfc_n = np.where(better, xf, np.where(c2, x, nfc))
            fnfc_n = np.where(better, fx, np.where(c2, fu, fnfc))
            xf_n, fx_n = np.where(better, x, xf), np.where(better, fu, fx)
            # fits already converged keep their state (their e and rat no longer matter)
            a, b = np.where(on, a_n, a), np.where(on, b_n, b)
            fulc, ffulc, nfc, fnfc = (np.where(on, u, w) for u, w in ((fulc_n, fulc), (ffulc_n, ffulc),
                                                                        (nfc_n, nfc), (fnfc_n, fnfc)))
            xf, fx = np.where(on, xf_n, xf), np.where(on, fx_n, fx)
            xm = 0.5 * (a + b)
            tol1 = sqrt_eps * np.abs(xf) + xatol / 3.0
            tol2 = 2.0 * tol1
    return xf


def discrete_time_constant(lam: float, dt: float) -> float:
    """Time constant of the ideal sampled loop ``e_{k+1} = (1 - lambda dt) e_k``; ``1/lambda`` as
    ``dt -> 0``."""
    x = 1.0 - lam * dt
    return float(-dt / np.log(x)) if 0.0 < x < 1.0 else float("nan")
