"""The attitude model of :mod:`sim.attitude` against exact and float64 references: eq. 10's
bias bits, the bias summer against exact rational means, the DCM update against float64, the
accuracy bound of the 6/18 format on a 60 s profile, and the analytic motion's consistency."""

from fractions import Fraction

import numpy as np
import pytest

from hdl.formats import FloatFormat, FixedFormat
from kit import TICK, sensor_rates
from sim import attitude, fastcore, fpmodel


def test_bias_bits_follow_eq_10():
    f = attitude.DEFAULT_SAMPLE_RATE
    # T_i f = 16 666.7 samples for 50 s: 2**15 = 32 768 samples, T'_i = 98.3 s.
    assert attitude.bias_bits(50, f) == 15
    assert attitude.modified_init_period(15, f) == Fraction(32768 * 3, 1000)
    # The paper's "50 minute": 10**6 samples, 2**20, T'_i = 3145.7 s (4.9 % longer).
    assert attitude.bias_bits(3000, f) == 20
    # Exact powers of two need no rounding up; one sample more needs a bit more.
    assert attitude.bias_bits(Fraction(3, 1000) * 1024, f) == 10
    assert attitude.bias_bits(Fraction(3, 1000) * 1025, f) == 11
    assert attitude.bias_bits(Fraction(1, 1000), f) == 0


@pytest.mark.parametrize("args, error", [
    ((0, 333), (ValueError, "init_period must be positive, not 0")),
    ((-5, 333), (ValueError, "init_period must be positive, not -5")),
    ((50, 0), (ValueError, "sample_rate must be positive, not 0")),
    ((2e7, 333), (ValueError, "init_period x sample_rate = 6.66e+09 samples needs "
                              "b_i = 33 > 32 bits")),
    (("x", 333), (ValueError, "Invalid literal for Fraction: 'x'")),
    ((None, 333), (TypeError, "init_period must be a number, not None")),
])
def test_bias_bits_rejects(args, error):
    with pytest.raises(error[0]) as info:
        attitude.bias_bits(*args)
    assert str(info.value) == error[1]


def test_correction_is_the_exact_mean_removed():
    rng = np.random.default_rng(1)
    b = 6
    rates = rng.integers(-(1 << 20), 1 << 20, (100, 3))
    total, corrected = attitude.correct(rates, b)
    for k in range(3):
        mean = Fraction(int(rates[:64, k].sum()), 64)
        for j in range(100 - 64):
            # corrected has b more fraction bits: value = corrected * 2**-b (in rate LSBs).
            assert Fraction(int(corrected[j, k]), 1 << b) == int(rates[64 + j, k]) - mean
    with pytest.raises(ValueError, match="at least 2\\*\\*b = 128 samples, not 100"):
        attitude.correct(rates, 7)


def canonical(fmt, words):
    """``words`` with the fraction of every zero exponent cleared: the words the arithmetic
    produces (exponent 0 is zero, whatever its fraction)."""
    zero_exp = (words >> np.uint64(fmt.frac_bits)) & np.uint64(fmt.max_exp) == 0
    return np.where(zero_exp, words & np.uint64(1 << (fmt.width - 1)), words)


def test_multiplying_by_one_is_exact_and_addition_commutes():
    # The direct form multiplies by the ones of I + Theta x and sums (t1 + t2) + t3; the
    # engines may skip the ones and swap operands only because of these two facts.
    fmt = FloatFormat(6, 18)
    rng = np.random.default_rng(2)
    words = canonical(fmt, rng.integers(0, 1 << fmt.width, 100_000, dtype=np.uint64))
    one = fpmodel.encode(fmt, 1.0)
    assert np.array_equal(fpmodel.mul(fmt, words, one), words)
    other = canonical(fmt, rng.integers(0, 1 << fmt.width, 100_000, dtype=np.uint64))
    assert np.array_equal(fpmodel.add(fmt, words, other), fpmodel.add(fmt, other, words))


def test_dcm_step_is_the_first_order_update():
    # With a long mantissa the update equals C (I + Theta x) in float64 to rounding.
    fmt = FloatFormat(8, 28)
    rng = np.random.default_rng(3)
    c64 = attitude.dcm_from_euler(*rng.uniform(-1, 1, 3))
    theta64 = rng.uniform(-0.01, 0.01, 3)
    c = fpmodel.encode(fmt, c64.ravel())
    theta = fpmodel.encode(fmt, theta64)
    got = fpmodel.decode(fmt, attitude.dcm_step(fmt, c, theta)).reshape(3, 3)
    x, y, z = fpmodel.decode(fmt, theta)
    want = fpmodel.decode(fmt, c).reshape(3, 3) @ np.array([[1, -z, y], [z, 1, -x],
                                                            [-y, x, 1]])
    assert np.allclose(got, want, rtol=0, atol=4e-8)


def test_motion_rates_are_the_derivative_of_its_attitude():
    # Body rates from the Euler kinematics agree with C^T dC/dt of eq. 6 (central difference).
    motion = attitude.fig7_motion()
    t = np.linspace(0.5, 59.5, 400)
    h = 1e-5
    dc = (motion.attitude(t + h) - motion.attitude(t - h)) / (2 * h)
    omega_x = np.swapaxes(motion.attitude(t), -1, -2) @ dc
    skew = np.stack([omega_x[:, 2, 1], omega_x[:, 0, 2], omega_x[:, 1, 0]], -1)
    assert np.allclose(skew, motion.body_rates(t), atol=1e-6)
    assert np.abs(motion.body_rates(t)).max() > 0.3      # the motion does move


def test_paper_format_arithmetic_error_within_a_hundredth_of_a_degree():
    """The accuracy bound: roll and pitch of the 6/18 core against the float64 DCM of
    the same inputs over the 60 s profile (arithmetic error alone). The 60 s run is the
    model's compiled twin's, which tests/test_fastcore.py holds to the model bit for bit."""
    fmt, angle = FloatFormat(6, 18), FixedFormat(2, 14)
    f = float(attitude.DEFAULT_SAMPLE_RATE)
    t = np.arange(1, int(60 * f) + 1) / f
    rates = sensor_rates(attitude.fig7_motion().body_rates(t))
    dt = np.full(len(t), TICK, np.int64)
    rf, df = attitude.corrected_format(21, 16, 0), attitude.dt_format(18, 10)
    c, angles, _, _ = fastcore.run_core(fmt, rf, df, angle, rates, dt)
    ref = attitude.reference_propagate(rates / 2**16 * (dt / 2**10)[:, None])
    got = fpmodel.decode(fmt, c).reshape(-1, 3, 3)
    roll_err = np.degrees(np.abs(got[:, 2, 1] - ref[:, 2, 1])).max()
    pitch_err = np.degrees(np.abs(got[:, 2, 0] - ref[:, 2, 0])).max()
    assert roll_err <= 0.01 and pitch_err <= 0.01
    # And the Euler output is those elements to 2**-14 rad.
    assert np.abs(angles[:, 0] / 2**14 - got[:, 2, 1]).max() <= 2**-15
    assert np.abs(angles[:, 1] / 2**14 + got[:, 2, 0]).max() <= 2**-15


def test_renormalization_keeps_the_matrix_orthogonal():
    # A coarse format drifts from orthogonality over 30 s of the profile (0.12 off); renormalising
    # every 10 updates holds it within a few of its 2**-12 steps.
    fmt = FloatFormat(6, 12)
    f = float(attitude.DEFAULT_SAMPLE_RATE)
    t = np.arange(1, int(30 * f) + 1) / f
    rates = sensor_rates(attitude.fig7_motion().body_rates(t))
    dt = np.full(len(t), TICK)
    rf, df = attitude.corrected_format(21, 16, 0), attitude.dt_format(18, 10)

    def worst(every):
        # The model's compiled twin (tests/test_fastcore.py: the same words as the model).
        c = fastcore.run_core(fmt, rf, df, FixedFormat(2, 14), rates, dt,
                              renormalize_every=every)[0]
        m = fpmodel.decode(fmt, c).reshape(-1, 3, 3)
        return np.abs(m @ np.swapaxes(m, -1, -2) - np.eye(3)).max()

    plain, renormalised = worst(0), worst(10)
    assert renormalised < plain / 10 and renormalised < 20 * 2 ** -12
