"""The tests' shared kit: the sensor's constants restated from its protocol (independently of
hdl/params.py, which tests/test_params.py checks against them), sensor data sets for the
attitude core and their model run, and the cross-simulation's recorded pysim run, made once
per test process. The pysim set-up and the stream transaction are :mod:`gyrostab.pysim`'s."""

from fractions import Fraction

import numpy as np

from gyrostab import crosssim
from sim import attitude


#: 3DM-GX1 protocol: rad/s per rate count = GyroGainScale / 32 768 000, GyroGainScale 8500.
GX1_COUNT = Fraction(8500, 32_768_000)
#: The sensor interface's rates: counts x 17 with 16 fraction bits (the paper's 17 x 2**-16).
RATE_GAIN, RATE_WIDTH, RATE_FRAC = 17, 21, 16
#: Its dt: ticks x 3 with 10 fraction bits (a 3 ms tick, Table 2's 10 bits).
TICK, DT_WIDTH, TIME_SCALE = 3, 18, 10


def sensor_rates(rates):
    """The sensor interface's words for ``rates`` (rad/s, array-like): the GX1's counts,
    rounded and clipped to its 16-bit word, times :data:`RATE_GAIN`."""
    counts = np.clip(np.round(np.asarray(rates) / float(GX1_COUNT)), -32768, 32767)
    return counts.astype(np.int64) * RATE_GAIN


def sensor_samples(start, n, b, bias=(0.012, -0.021, 0.004), seed=0):
    """Sensor-interface rates and dt: ``2**b`` samples at rest (bias only), then ``n`` samples
    of the Fig. 7 motion from ``start`` seconds, with bias and a little noise."""
    rng = np.random.default_rng(seed)
    f = float(attitude.DEFAULT_SAMPLE_RATE)
    t = start + np.arange(n) / f
    motion = attitude.fig7_motion().body_rates(t)
    true = np.concatenate([np.zeros((1 << b, 3)), motion]) + np.asarray(bias)
    noisy = true + rng.normal(0, 0.002, true.shape)
    rates = sensor_rates(noisy)
    return rates, np.full(len(rates), TICK, np.int64)


def model_run(fmt, b, rates, dt, angle, renormalize=0):
    """The golden model of the attitude core on sensor data sets: ``(corrected rates, dt of
    the updates, the matrices, the Euler angles)``."""
    _, corrected = attitude.correct(rates, b)
    dt = dt[1 << b:]
    rf = attitude.corrected_format(RATE_WIDTH, RATE_FRAC, b)
    df = attitude.dt_format(DT_WIDTH, TIME_SCALE)
    theta = attitude.increments(fmt, rf, df, corrected, dt)
    c = attitude.propagate(fmt, theta, renormalize_every=renormalize)
    return corrected, dt, c, attitude.euler(fmt, angle, c)


_recorded = {}


def recorded(architecture):
    """The cross-simulation's pysim run of ``architecture``: ``(stimulus, trace)``, once per
    test process (the tests that share it share an xdist group)."""
    if architecture not in _recorded:
        stimulus, trace, _ = crosssim.SCENARIO.record(architecture)
        _recorded[architecture] = stimulus, trace
    return _recorded[architecture]
