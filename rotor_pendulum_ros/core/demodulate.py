"""Harmonic phasors of sampled root loads over a sliding window of whole revolutions.

A channel sampled at times t_i with rotor azimuth psi_i is fitted, by least squares over
the samples of the last ``revolutions`` revolutions, with a constant and the harmonics of
the orders k in ``orders``

    y(t) = c + sum_k Re(A_k e^{i k psi}) = c + sum_k a_k cos(k psi) - b_k sin(k psi),

A_k = a_k + i b_k the harmonic of order k in the e^{i omega t} convention of the model
(omega t = k psi): the same phasor as the root loads ``Estimator`` predicts.  Orders
present in the signal but not fitted leak into the fitted ones where the window is not
whole revolutions of even sampling; fit every order the signal carries.  The regressors
are known, so the least-squares estimate is unbiased and efficient under white Gaussian noise: its
covariance s^2 (X^T X)^-1 is the Cramer-Rao bound of the linear model (sampling jitter and
irregular sampling included, since X is built from the samples' own azimuths), with s^2
the residual variance.  Running sums of X^T X and X^T y make each sample O(1); the window
is refreshed from its samples once a revolution so that round-off does not accumulate.
The estimate describes the window: its latency is half the window, ``revolutions`` / 2
revolutions (at 6 rev/s and 4 revolutions, 0.33 s).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math

import numpy as np


@dataclass
class Phasors:
    """Phasors of every order and channel over one window: ``value`` complex, ``std`` the
    standard deviations of their real and imaginary parts, ``offset`` the
    fitted constants, ``samples`` in the window, ``revolutions`` it spans, ``time`` its
    newest sample's time."""

    orders: tuple
    value: np.ndarray  # (n_orders, n_channels)
    std: np.ndarray  # (n_orders, n_channels, 2)
    offset: np.ndarray
    samples: int
    revolutions: float
    time: float


class SlidingDemodulator:
    """Phasors of the ``orders`` of ``channels`` signals over the last ``revolutions``
    revolutions of azimuth."""

    def __init__(self, orders, channels=5, revolutions=4.0):
        orders = tuple(orders)
        if not orders or any(
            isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1 for k in orders
        ) or len(set(orders)) != len(orders):
            raise ValueError("orders must be distinct integers >= 1")
        if not revolutions > 0:
            raise ValueError("revolutions must be > 0")
        self.orders = tuple(int(k) for k in orders)
        self._k = np.array(self.orders, dtype=float)
        self.n = int(channels)
        self.p = 1 + 2 * len(self.orders)
        self.span = 2.0 * math.pi * float(revolutions)
        self.buf = deque()  # (t, psi, x (p,), y (n,))
        self.reset()

    def reset(self):
        self.buf.clear()
        self._xx = np.zeros((self.p, self.p))
        self._xy = np.zeros((self.p, self.n))
        self._yy = np.zeros(self.n)
        self._refresh_at = None
        self.pruned = False

    def _regressors(self, psi):
        a = self._k * psi
        return np.concatenate([[1.0], np.cos(a), -np.sin(a)])

    def add(self, t, psi, y):
        """One sample: time [s], unwrapped azimuth psi [rad] (non-decreasing), values
        ``y`` (n_channels,).  A sample going back in azimuth restarts the window."""
        y = np.asarray(y, dtype=float).reshape(self.n)
        if self.buf and psi < self.buf[-1][1]:
            self.reset()
        x = self._regressors(psi)
        self.buf.append((float(t), float(psi), x, y))
        self._xx += np.outer(x, x)
        self._xy += np.outer(x, y)
        self._yy += y * y
        while self.buf and psi - self.buf[0][1] > self.span:
            _, _, xo, yo = self.buf.popleft()
            self._xx -= np.outer(xo, xo)
            self._xy -= np.outer(xo, yo)
            self._yy -= yo * yo
            self.pruned = True
        if self._refresh_at is None or psi >= self._refresh_at:
            self._refresh()
            self._refresh_at = psi + 2.0 * math.pi

    def _refresh(self):
        X = np.array([b[2] for b in self.buf])
        Y = np.array([b[3] for b in self.buf])
        self._xx = X.T @ X
        self._xy = X.T @ Y
        self._yy = np.sum(Y * Y, axis=0)

    @property
    def full(self):
        """True once the window spans its revolutions (a sample has left it)."""
        return self.pruned

    def phasors(self):
        """The window's :class:`Phasors`, or None with too few samples or a singular
        window."""
        m = len(self.buf)
        if m <= self.p:
            return None
        try:
            inv = np.linalg.inv(self._xx)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(inv)) or np.linalg.cond(self._xx) > 1e12:
            return None
        beta = inv @ self._xy  # (p, n)
        rss = np.maximum(self._yy - np.sum(beta * self._xy, axis=0), 0.0)
        s2 = rss / (m - self.p)
        q = len(self.orders)
        d = np.diag(inv)
        std = np.sqrt(
            np.stack([np.outer(d[1: 1 + q], s2), np.outer(d[1 + q:], s2)], axis=-1)
        )
        return Phasors(
            orders=self.orders,
            value=beta[1: 1 + q] + 1j * beta[1 + q:],
            std=std,
            offset=beta[0],
            samples=m,
            revolutions=(self.buf[-1][1] - self.buf[0][1]) / (2.0 * math.pi),
            time=self.buf[-1][0],
        )
