"""Demodulation of sampled root loads into harmonic phasors (``core.demodulate``).

Source: the Cramer-Rao bound of the linear Gaussian model, sigma^2 (X^T X)^-1 with X the
regressors of the samples' own azimuths (jittered 1 kHz sampling), computed here with
numpy from the sampling times alone; the synthetic signal's known harmonics.
"""

import math

import numpy as np
import pytest

from rotor_pendulum_ros.core.demodulate import SlidingDemodulator

W, ORDERS, REVS, SIGMA = 37.7, (1, 2, 3, 4, 5, 6), 4.0, 50.0


def _signal(rng, t, psi, truth, offset):
    y = offset[None, :] + sum(
        np.real(truth[i][None, :] * np.exp(1j * k * psi)[:, None]) for i, k in enumerate(ORDERS)
    )
    return y + SIGMA * rng.standard_normal(y.shape)


@pytest.mark.slow
def test_phasors_reach_the_cramer_rao_bound_with_jitter_and_noise():
    """300 noisy series at 1 kHz with +-0.3 ms jitter, six harmonics in five channels: the
    estimated 4/rev phasors are unbiased, their spread is the Cramer-Rao bound within 10 %
    (the spread's own sampling error over 300 trials is about 4 %), and so is the standard
    deviation the demodulator reports."""
    rng = np.random.default_rng(4)
    n = 1000
    t = np.arange(n) * 1e-3 + rng.uniform(-3e-4, 3e-4, n)
    psi = W * t + 0.3
    truth = [rng.normal(0, 1000, 5) + 1j * rng.normal(0, 1000, 5) for _ in ORDERS]
    offset = rng.normal(0, 5000, 5)
    ests, stds = [], []
    for _ in range(300):
        y = _signal(rng, t, psi, truth, offset)
        d = SlidingDemodulator(ORDERS, channels=5, revolutions=REVS)
        for i in range(n):
            d.add(t[i], psi[i], y[i])
        ph = d.phasors()
        ests.append(ph.value[ORDERS.index(4)])
        stds.append(ph.std[ORDERS.index(4)])
    assert d.full and ph.revolutions <= REVS
    # the bound for the window's own samples
    win = psi >= psi[-1] - 2 * math.pi * REVS
    k = np.array(ORDERS, float)
    X = np.concatenate(
        [np.ones((win.sum(), 1)), np.cos(np.outer(psi[win], k)), -np.sin(np.outer(psi[win], k))],
        axis=1,
    )
    C = SIGMA**2 * np.linalg.inv(X.T @ X)
    j = ORDERS.index(4)
    crb = np.sqrt([C[1 + j, 1 + j], C[1 + len(ORDERS) + j, 1 + len(ORDERS) + j]])
    ests = np.array(ests)
    spread = np.stack([ests.real.std(axis=0), ests.imag.std(axis=0)], axis=-1)
    np.testing.assert_allclose(spread, np.broadcast_to(crb, spread.shape), rtol=0.10)
    np.testing.assert_allclose(np.mean(stds, axis=0), np.broadcast_to(crb, spread.shape),
                               rtol=0.10)
    bias = np.abs(ests.mean(axis=0) - truth[j])
    assert np.all(bias < 4 * crb.max() / math.sqrt(300))


def test_a_noise_free_signal_gives_its_phasors_exactly_and_the_window_slides():
    rng = np.random.default_rng(1)
    t = np.arange(3000) * 1e-3 + rng.uniform(-3e-4, 3e-4, 3000)
    psi = W * t
    truth = [rng.normal(0, 1000, 5) + 1j * rng.normal(0, 1000, 5) for _ in ORDERS]
    clean = sum(np.real(truth[i][None, :] * np.exp(1j * k * psi)[:, None])
                for i, k in enumerate(ORDERS))
    d = SlidingDemodulator(ORDERS, channels=5, revolutions=REVS)
    for i in range(3000):
        d.add(t[i], psi[i], clean[i])
    ph = d.phasors()
    for i in range(len(ORDERS)):  # round-off of the running sums, refreshed every revolution
        np.testing.assert_allclose(ph.value[i], truth[i], rtol=1e-9, atol=1e-7)
    assert ph.samples < 3000 and ph.revolutions <= REVS  # only the window's samples
    # azimuth going back (a new run) restarts the window
    d.add(10.0, 0.0, clean[0])
    assert len(d.buf) == 1 and not d.full
