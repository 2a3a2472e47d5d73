"""A gyro noise simulator with given angle random walk and bias instability (paper, "Allan
Variance Analysis", Table 1), quantised like the GX1.

The rate error of each axis is

* white noise of density A (angle random walk): per sample ``A' sqrt(f)`` with
  ``A' = A pi / 180 / 60`` rad/s/sqrt(Hz) for A in deg/sqrt(hr);
* bias instability: a sum of first-order Gauss-Markov processes with correlation times spaced
  half a decade apart over 2-2000 s, all of one variance. Each one's Allan variance is
  ``q**2 (T/tau)**2 (2 tau/T - 3 + 4 exp(-tau/T) - exp(-2 tau/T))``, rising as sqrt(tau) below
  T and falling as 1/sqrt(tau) above it; equal ones half a decade apart sum to a curve flat
  within a few percent between about 5 and 3000 s, the flicker floor of a MEMS gyro. Their
  variance is set so that the minimum of the whole curve (white noise included) over
  0.01-500 s, the intervals a 6.7 h log resolves within 10 % (eq. 2), is
  ``B sqrt(2 ln 2 / pi)``: the flat level that eq. 4 reads as B;
* a constant bias.

:meth:`GyroNoise.counts` rounds the rate to the GX1's counts of 8500 / 32 768 000 rad/s
(= 17 x 2**-16, GX1 protocol: GyroGainScale). :meth:`GyroNoise.allan` is the analytic Allan
deviation of the model, for checks.
"""

import math

import numpy as np
from numba import njit

from hdl.params import COUNT
from sim.allan import DEG_HR_PER_RAD_S


__all__ = ["GyroNoise", "GM_TAUS"]


#: The Gauss-Markov correlation times, s.
GM_TAUS = tuple(2 * 10 ** (k / 2) for k in range(7))
_FLAT = math.sqrt(2 * math.log(2) / math.pi)        # eq. 4: flat level = B x this


@njit(cache=True)
def _markov(a, drive, out):
    """out[k] = a out[k-1] + drive[k] for k >= 1, per column, from the caller's out[0] (a
    draw from the stationary distribution)."""
    for j in range(out.shape[1]):
        x = out[0, j]
        for k in range(1, out.shape[0]):
            x = a * x + drive[k, j]
            out[k, j] = x


def _gm_avar(tau, T):
    x = tau / T
    return (2 * x - 3 + 4 * np.exp(-x) - np.exp(-2 * x)) / x**2


class GyroNoise:
    """Gyro rate errors with angle random walk ``arw`` (deg/sqrt(hr)) and bias instability
    ``bi`` (deg/hr) per axis, at ``sample_rate`` Hz, plus a constant ``bias`` (rad/s)."""

    def __init__(self, arw, bi, *, sample_rate=1000 / 3, bias=0.0, seed=None):
        self.arw = np.atleast_1d(np.asarray(arw, np.float64))
        self.bi = np.atleast_1d(np.asarray(bi, np.float64))
        if self.arw.shape != self.bi.shape or np.any(self.arw <= 0) or np.any(self.bi <= 0):
            raise ValueError(f"arw and bi must be positive, one per axis, not {arw!r} and "
                             f"{bi!r}")
        if not sample_rate > 0:
            raise ValueError(f"sample_rate must be positive, not {sample_rate!r}")
        self.sample_rate = float(sample_rate)
        self.bias = np.broadcast_to(np.asarray(bias, np.float64), self.arw.shape)
        self.rng = np.random.default_rng(seed)
        # White noise density, rad/s/sqrt(Hz).
        self.density = self.arw * math.pi / 180 / 60
        # The Gauss-Markov standard deviation per axis: the curve's minimum at B's level.
        grid = np.logspace(-2, math.log10(500), 2000)
        white = self.density[:, None] ** 2 / grid
        shape = sum(_gm_avar(grid, T) for T in GM_TAUS)
        target = (self.bi / DEG_HR_PER_RAD_S * _FLAT)[:, None] ** 2
        # min over tau of (white + q^2 shape) = target: bisect q^2 per axis.
        self.q = np.empty(len(self.arw))
        for axis in range(len(self.arw)):
            lo, hi = 0.0, float(target[axis, 0] / shape.min()) * 4
            if (white[axis]).min() >= target[axis, 0]:
                raise ValueError(f"axis {axis}: the white noise alone (A = {self.arw[axis]}) "
                                 f"lies above the bias instability floor (B = "
                                 f"{self.bi[axis]}) everywhere in 0.01-500 s")
            for _ in range(200):
                mid = (lo + hi) / 2
                if (white[axis] + mid * shape).min() < target[axis, 0]:
                    lo = mid
                else:
                    hi = mid
            self.q[axis] = math.sqrt((lo + hi) / 2)

    def allan(self, tau):
        """The analytic Allan deviation (rad/s), ``(len(tau), axes)``, without quantisation."""
        tau = np.asarray(tau, np.float64)[:, None]
        shape = sum(_gm_avar(tau, T) for T in GM_TAUS)
        return np.sqrt(self.density**2 / tau + self.q**2 * shape)

    def angle_sigma(self, n, init, dt=None):
        """The one-sigma angle error (rad), ``(len(n), axes)``, of integrating this gyro for
        ``n`` samples (array-like) after its bias was estimated as the mean of the ``init``
        samples just before, each sample weighted by ``dt`` seconds (default 1 /
        sample_rate); exact for the model, from the autocovariances: for a window sum S_P of
        the n samples and the mean m of the init window,
        ``Var(dt (S_P - n m)) = dt**2 (Var S_P + n**2 Var m - 2 n Cov(S_P, m))``, with white
        noise (the random walk and the counts' rounding, Delta**2 / 12) and, per
        Gauss-Markov process of variance q**2 and lag-one correlation a,
        ``Var S_L = q**2 (L (1 + a) / (1 - a) - 2 a (1 - a**L) / (1 - a)**2)`` and
        ``Cov(S_P, S_I) = q**2 (1 - a**n) / (1 - a) a (1 - a**init) / (1 - a)``."""
        n = np.asarray(n, np.float64)[:, None]
        dt = 1 / self.sample_rate if dt is None else dt
        m = float(init)
        white = self.density**2 * self.sample_rate + COUNT**2 / 12
        var = white * n + n**2 * white / m
        for T in GM_TAUS:
            a = math.exp(-1 / (self.sample_rate * T))
            q2 = self.q**2

            def window(L):
                return q2 * (L * (1 + a) / (1 - a) - 2 * a * (1 - a**L) / (1 - a) ** 2)

            cov = q2 * (1 - a**n) / (1 - a) * a * (1 - a**m) / (1 - a) / m
            var = var + window(n) + n**2 * window(m) / m**2 - 2 * n * cov
        return dt * np.sqrt(var)

    def rates(self, n):
        """``n`` samples of rate (rad/s), ``(n, axes)``."""
        axes = len(self.arw)
        dt = 1 / self.sample_rate
        out = self.bias + self.density * math.sqrt(self.sample_rate) * \
            self.rng.standard_normal((n, axes))
        for T in GM_TAUS:
            a = math.exp(-dt / T)
            drive = self.rng.standard_normal((n, axes)) * (self.q * math.sqrt(1 - a * a))
            x = np.empty((n, axes))
            x[0] = self.rng.standard_normal(axes) * self.q        # stationary start
            _markov(a, drive, x)
            out += x
        return out

    def counts(self, n):
        """``n`` samples as GX1 rate counts (int), ``(n, axes)``."""
        return np.round(self.rates(n) / COUNT).astype(np.int64)
