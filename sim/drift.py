"""The attitude error model of eq. 13 over arrays of time (paper, "Radio Receiver Interface",
Fig. 6); the equation, Table 1 and the stick scale it sets are in :mod:`hdl.params`.

Without aiding, the bias-compensated attitude drifts: sigma(t) = (A sqrt(t) + B t)(1 + S_r)
(eq. 13), with the angle random walk A and bias instability B of the gyro (Table 1, from the
Allan variance) and S_r the relative rounding error of the time scale factor (Table 2). The
pilot holds the drift off with the stick, so the stick's full deflection must command at
least the two-sigma drift of the flight's duration: "from Fig. 6 a scale factor corresponding
to +-13 degrees accommodates five minutes of flight".
"""

import numpy as np

from hdl import params
from hdl.params import DEFAULT_TICK_PERIOD


__all__ = ["sigma"]


def sigma(t, coefficients, time_scale_bits=10, tick_period=DEFAULT_TICK_PERIOD):
    """:func:`hdl.params.sigma` (eq. 13, in degrees) at every element of ``t`` (seconds,
    array-like), for a gyro's :class:`hdl.params.NoiseCoefficients`."""
    t = np.asarray(t, np.float64)
    if np.any(t < 0):
        raise ValueError(f"t must not be negative, not {t[t < 0].flat[0]}")
    return np.vectorize(lambda x: params.sigma(float(x), coefficients, time_scale_bits,
                                               tick_period), otypes=[np.float64])(t)
