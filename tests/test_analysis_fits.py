"""The exponential fit recovers known time constants and offsets from synthetic decays."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vslog_analysis import discrete_time_constant, fit_exponential


@settings(max_examples=60, deadline=None)
@given(st.floats(0.1, 5.0), st.lists(st.floats(-50, 50), min_size=4, max_size=4),
       st.lists(st.floats(-50, 50), min_size=4, max_size=4))
def test_recovers_tau_and_offset(tau, offset, amplitude) -> None:
    amplitude = np.asarray(amplitude)
    if np.abs(amplitude).max() < 1.0:
        amplitude = amplitude + 5.0
    t = np.arange(300) / 30.0
    y = np.asarray(offset) + amplitude * np.exp(-t[:, None] / tau)
    fit = fit_exponential(t, y)
    assert fit.ok
    assert fit.tau_s == pytest.approx(tau, rel=1e-5)
    np.testing.assert_allclose(fit.offset, offset, atol=1e-4 * np.abs(amplitude).max())
    assert fit.r2 > 0.999999


def test_noise_and_time_origin() -> None:
    rng = np.random.default_rng(0)
    t = 5.0 + np.arange(300) / 30.0  # a phase that does not start at t = 0
    y = 3.0 + 20.0 * np.exp(-(t - 5.0) / 0.7) + rng.normal(0, 0.1, 300)
    fit = fit_exponential(t, y)
    assert fit.tau_s == pytest.approx(0.7, rel=0.02)
    assert fit.offset[0] == pytest.approx(3.0, abs=0.05)


def test_nan_samples_are_dropped() -> None:
    t = np.arange(300) / 30.0
    y = 10 * np.exp(-t / 1.2)
    y[50:60] = np.nan  # lost features
    fit = fit_exponential(t, y)
    assert fit.n_points == 290 and fit.tau_s == pytest.approx(1.2, rel=1e-5)


@pytest.mark.parametrize("y, why", [(np.full(300, 4.0), "constant"), (np.arange(3.0), "too few"),
                                    (np.linspace(0, 1, 300), "bound")])
def test_no_decay_gives_nan_with_a_reason(y, why) -> None:
    fit = fit_exponential(np.arange(len(y)) / 30.0, y)
    assert not fit.ok and why in fit.reason


def test_sampled_loop_time_constant() -> None:
    dt, lam = 1 / 30, 1.0
    e = (1 - lam * dt) ** np.arange(300)
    assert fit_exponential(np.arange(300) * dt, e).tau_s == pytest.approx(discrete_time_constant(lam, dt), rel=1e-6)
    assert discrete_time_constant(lam, dt) == pytest.approx(1 / lam, rel=0.02)


def _random_fits(n: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        T, k = int(rng.integers(20, 400)), int(rng.integers(1, 7))
        t = rng.uniform(0, 3) + np.arange(T) / 30.0
        y = (rng.normal(size=k) + 10 * rng.normal(size=k) * np.exp(-(t - t[0])[:, None] / rng.uniform(0.1, 5))
             + rng.uniform(0, 1) * rng.normal(size=(T, k)))
        out.append((t, y))
    return out


def test_many_fits_at_once_equal_each_fit_alone() -> None:
    from vslog_analysis.fits import fit_exponential_many

    samples = _random_fits(40)
    samples += [samples[0]] * 3 + [samples[1]]  # several fits of one shape: one array
    for (t, y), many in zip(samples, fit_exponential_many(samples), strict=True):
        alone = fit_exponential(t, y)
        assert many.reason == alone.reason and many.n_points == alone.n_points
        np.testing.assert_array_equal([many.tau_s, many.r2, *many.offset], [alone.tau_s, alone.r2, *alone.offset])


def test_the_vectorised_brent_search_is_scipys_bounded_brent_step_for_step() -> None:
    from scipy.optimize import minimize_scalar

    from vslog_analysis import fits

    for t, y in _random_fits(30, seed=1):
        t = t - t[0]
        yc = y - y.mean(0)
        sst = np.array([np.einsum("tk,tk->", yc, yc)])

        def f(g: np.ndarray, t=t, yc=yc, sst=sst) -> np.ndarray:
            return fits._ssr(t[None], yc[None], sst, np.exp(g)[:, None])[:, 0]

        a, b = np.log(0.05), np.log(3.0)
        ref = minimize_scalar(lambda g, f=f: float(f(np.array([g]))[0]), bounds=(a, b), method="bounded",
                              options={"xatol": fits.XATOL})
        assert fits._bounded_brent(f, np.array([a]), np.array([b]))[0] == ref.x
