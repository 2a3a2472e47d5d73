"""The attitude model of :mod:`sim.attitude` against exact and float64 references: eq. 10's
bias bits, the bias summer against exact rational means, the DCM update against float64, the
accuracy bound of the 6/18 format over several motions of the Fig. 7-like family, the
analytic motions' consistency and ranges, the aided model against float64 and the
accelerometer filter against its transfer function."""

from fractions import Fraction

import numpy as np
import pytest

from hdl.formats import FloatFormat, FixedFormat
from hdl.params import INTEGRAL_LIMIT_EXP, ACCEL_FILTER_SHIFT, accel_filter
from kit import TICK, sensor_rates
from sim import attitude, fastcore, fpmodel

#: GX1 protocol: accelerometer counts per g at AccelGainScale 7000 (32 768 000 / 7000).
G_COUNTS = 32_768_000 / 7000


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


@pytest.mark.parametrize("seed", [None, 0, 1, 2])
def test_motion_rates_are_the_derivative_of_its_attitude(seed):
    # Body rates from the Euler kinematics agree with C^T dC/dt of eq. 6 (central difference),
    # for the project's motion (None) and motions of the family.
    motion = attitude.fig7_motion() if seed is None else attitude.fig7_like_motion(seed)
    t = np.linspace(0.5, 59.5, 400)
    h = 1e-5
    dc = (motion.attitude(t + h) - motion.attitude(t - h)) / (2 * h)
    omega_x = np.swapaxes(motion.attitude(t), -1, -2) @ dc
    skew = np.stack([omega_x[:, 2, 1], omega_x[:, 0, 2], omega_x[:, 1, 0]], -1)
    assert np.allclose(skew, motion.body_rates(t), atol=1e-6)
    assert np.abs(motion.body_rates(t)).max() > 0.3      # the motion does move


def test_family_is_doublets_then_an_oscillation_within_its_ranges():
    ranges = attitude.FIG7_FAMILY

    def within(name, value):
        lo, hi = ranges[name]
        return lo <= value <= hi

    f = float(attitude.DEFAULT_SAMPLE_RATE)
    t = np.arange(1, int(60 * f) + 1) / f
    starts = []
    for k in range(40):
        motion = attitude.fig7_like_motion((7, k))
        p = motion.parameters
        doublets = sorted(p["doublets"])                  # by start: the order they come in
        assert within("first_doublet_s", doublets[0][0])
        for (s0, n0, _), (s1, _, _) in zip(doublets, doublets[1:]):
            assert within("doublet_gap_s", s1 - (s0 + n0))
        for _, length, amplitude in doublets:
            assert within("doublet_length_s", length)
            assert within("doublet_amplitude_deg", np.degrees(abs(amplitude)))
        last_end = doublets[-1][0] + doublets[-1][1]
        assert within("oscillation_delay_s", p["oscillation_start"] - last_end)
        for amplitude, frequency, phase in p["oscillations"]:
            assert within("oscillation_amplitude_deg", np.degrees(amplitude))
            assert within("oscillation_frequency_hz", frequency)
            assert within("oscillation_phase_rad", phase)
        starts.append([d[0] for d in p["doublets"]])
        # Still before the first doublet; each axis still between its doublet and the
        # oscillation, at rest outside its doublet until then.
        angles = motion.angles(t)
        assert np.all(angles[t < doublets[0][0]] == 0)
        for axis, (start, length, amplitude) in enumerate(p["doublets"]):
            between = (t > start + length) & (t < p["oscillation_start"])
            assert np.all(angles[between, axis] == 0)
            during = (t > start) & (t < start + length)
            assert np.abs(angles[during, axis]).max() == pytest.approx(abs(amplitude), rel=1e-3)
        # Every rate fits the sensor's word with room to spare (the docstring's 4.6 rad/s).
        assert np.abs(motion.body_rates(t)).max() < 4.6
    # Every axis goes first in some motion: the order is drawn too.
    assert set(np.argmin(starts, axis=1)) == {0, 1, 2}


def test_family_is_reproducible_and_ensembles_extend():
    t = np.linspace(0, 60, 2001)
    a, b = attitude.fig7_like_motion(3), attitude.fig7_like_motion(3)
    assert np.array_equal(a.body_rates(t), b.body_rates(t))
    assert not np.array_equal(a.body_rates(t), attitude.fig7_like_motion(4).body_rates(t))
    small, large = attitude.fig7_ensemble(2, seed=5), attitude.fig7_ensemble(4, seed=5)
    assert len(large) == 4
    for m, n in zip(small, large):
        assert np.array_equal(m.body_rates(t), n.body_rates(t))
    assert not np.array_equal(large[0].body_rates(t), attitude.fig7_ensemble(1, 6)[0]
                              .body_rates(t))


def _arithmetic_errors(fmt, motions, duration):
    """Per motion, the largest roll (C32) and pitch (-C31) error over ``duration`` s of the
    core's matrix and of its Q2.14 outputs against the float64 algorithm on the same inputs,
    in degrees: an array (motions, 4)."""
    angle = FixedFormat(2, 14)
    f = float(attitude.DEFAULT_SAMPLE_RATE)
    t = np.arange(1, int(duration * f) + 1) / f
    rf, df = attitude.corrected_format(21, 16, 0), attitude.dt_format(18, 10)
    dt = np.full(len(t), TICK, np.int64)
    out = []
    for motion in motions:
        rates = sensor_rates(motion.body_rates(t))
        c, angles, overflow, saturated = fastcore.run_core(fmt, rf, df, angle, rates, dt)
        assert not overflow.any() and not saturated.any()
        ref = attitude.reference_propagate(rates / 2**16 * (dt / 2**10)[:, None])
        got = fpmodel.decode(fmt, c).reshape(-1, 3, 3)
        # The Euler outputs are those elements rounded to 2**-14 rad.
        assert np.abs(angles[:, 0] / 2**14 - got[:, 2, 1]).max() <= 2**-15
        assert np.abs(angles[:, 1] / 2**14 + got[:, 2, 0]).max() <= 2**-15
        out.append([np.abs(got[:, 2, 1] - ref[:, 2, 1]).max(),
                    np.abs(got[:, 2, 0] - ref[:, 2, 0]).max(),
                    np.abs(angles[:, 0] / 2**14 - ref[:, 2, 1]).max(),
                    np.abs(angles[:, 1] / 2**14 + ref[:, 2, 0]).max()])
    return np.degrees(out)


def test_paper_format_arithmetic_error_within_a_hundredth_of_a_degree():
    """The accuracy bound: roll and pitch of the 6/18 core against the float64 DCM of the same
    inputs (arithmetic error alone) over the first 30 s (the doublets and the oscillation's
    start) of six motions of the family, not of one: one motion's error is one draw of a random
    walk of roundings. Within 0.01 deg from the matrix, and 0.01 deg plus the output's rounding
    (2**-15 rad) at the Q2.14 output; `gyrostab study mantissa` gives the figures for 60 s runs
    (twice as long, and larger). A 16-bit mantissa breaks the bound, so it is not loose. The
    runs are the model's compiled twin's, which tests/test_fastcore.py holds to the model bit
    for bit."""
    motions = attitude.fig7_ensemble(6, seed=1)
    errors = _arithmetic_errors(FloatFormat(6, 18), motions, 30.0)
    half_lsb = np.degrees(2**-15)
    assert errors[:, :2].max() <= 0.01
    assert errors[:, 2:].max() <= 0.01 + half_lsb
    assert _arithmetic_errors(FloatFormat(6, 16), motions, 30.0)[:, :2].max() > 0.01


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


def reference_aided(rates, dt, accel_g, kp, ki, k, innovation=0.0):
    """The aided DCM of :mod:`sim.attitude`'s docstring in float64, written from Mahony's PI
    correction (its output held in fixed point, its integral within its limit) on the
    accelerometer through a first-order low-pass of 16 samples, weighted by the acceleration
    gate and the innovation gate (down to 1/16 from |e| = 1/sqrt(innovation) on): matrices
    ``(n, 3, 3)`` and the weights."""
    c, q, integral, f = np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3)
    cs, ws = [], []
    for omega, h, a in zip(rates, dt, accel_g):
        f = f + (a - f) / 16
        x, y, z = (omega + q) * h
        c = c @ np.array([[1.0, -z, y], [z, 1.0, -x], [-y, x, 1.0]])
        e = np.cross(c[2], f)                   # measured gravity -f against the bottom row
        w = (np.clip(1 - k / 2 * abs(1 - f @ f), 0, 1)
             * (np.clip(15 / 16 - innovation * (e @ e), 0, 1) + 1 / 16))
        # The integral held within +-2**INTEGRAL_LIMIT_EXP rad/s.
        limit = 2.0 ** INTEGRAL_LIMIT_EXP
        integral = np.clip(integral + ki * w * h * e, -limit, limit)
        # The correction in steps of 2**-18 rad/s, within +-1/8 (CORRECTION_SHIFT, Q2.14).
        q = np.clip(np.round((kp * w * e + integral) * 2**18), -2**15, 2**15 - 1) / 2**18
        cs.append(c), ws.append(w)
    return np.array(cs), np.array(ws)


@pytest.mark.parametrize("jolt, innovation", [(0.0, 0), (1.0, 0), (0.0, 16)])
def test_aided_model_is_the_pi_correction(jolt, innovation):
    """Aided, from a level start, a sensor at rest tilted 6 degrees in roll and -4 in pitch,
    with a gyro bias left over and linear accelerations of ``jolt`` g: the bit-accurate model
    follows float64 within its rounding (the diagonal, where the first-order update's growth
    of the norm is lost below the ones' unit in the last place, more loosely), the weights
    are float64's (near 1 at rest, reduced by the accelerations, and with an innovation gate
    by the start's 7 degrees of error) and, at rest, roll and pitch come to the tilt (from 6
    and 4 degrees off to a tenth of that, in 3.3 s)."""
    from hdl.params import AidingGains, Gain
    fmt = FloatFormat(6, 18)
    rf, df = attitude.corrected_format(21, 16, 9), attitude.dt_format(18, 10)
    n, rng = 1000, np.random.default_rng(2)
    phi, theta = np.radians(6.0), np.radians(-4.0)
    f = np.array([np.sin(theta), -np.sin(phi) * np.cos(theta), -np.cos(phi) * np.cos(theta)])
    accel = np.round((f + rng.normal(0, jolt, (n, 3))) * G_COUNTS).astype(np.int64)
    bias = np.array([0.004, -0.003, 0.0])              # rad/s left after the bias summer
    corrected = np.tile(np.round(bias * 2 ** rf.frac_bits).astype(np.int64), (n, 1))
    dt = np.full(n, TICK)
    gains = AidingGains(kp=Gain(1, 2), ki=Gain(1, 2), gate=Gain(1, 1),
                        innovation=Gain(innovation, 0))
    c, _, _, w = attitude.propagate_aided(fmt, rf, df, corrected, dt, accel, gains=gains)
    ref_c, ref_w = reference_aided(corrected / 2 ** rf.frac_bits, dt / 2 ** df.frac_bits,
                                   accel / G_COUNTS, 4.0, 4.0, 2.0, innovation)
    got, w = fpmodel.decode(fmt, c).reshape(n, 3, 3), fpmodel.decode(fmt, w)
    off = ~np.eye(3, dtype=bool)
    assert np.abs(got - ref_c)[:, off].max() < 3e-4
    assert np.abs(got - ref_c).max() < 1e-3
    assert np.abs(w - ref_w).max() < 1e-3     # the filter's floor, 1/16 count, aside
    if innovation:                              # the start's error gated
        _, ungated = reference_aided(corrected / 2 ** rf.frac_bits, dt / 2 ** df.frac_bits,
                                     accel / G_COUNTS, 4.0, 4.0, 2.0)
        assert (ungated - w).max() > 0.1
    if jolt == 0:
        assert (w[-300:] > 0.998).all()
        assert abs(got[-1, 2, 1] - np.sin(phi) * np.cos(theta)) < 1e-2       # roll C32
        assert abs(-got[-1, 2, 0] - np.sin(theta)) < 1e-2                    # pitch -C31
    else:
        assert w[100:].mean() < 0.8 and (w == 0).any()


def test_accel_filter_cuts_the_hover_vibration_as_its_transfer_function():
    """The accelerometer filter on a 90 Hz vibration (the rotors' in the hover, sampled at the
    GX1's 333 Hz) of 0.5 g: after it settles, the output's amplitude is the first-order
    filter's ``|H| = 2**-s / |1 - (1 - 2**-s) e**-jw|`` of the input's, about 1/23, within its
    floor's rounding."""
    s = ACCEL_FILTER_SHIFT
    fs, f0, amplitude = float(attitude.DEFAULT_SAMPLE_RATE), 90.0, 0.5 * G_COUNTS
    k = np.arange(4000)
    raw = np.round(amplitude * np.sin(2 * np.pi * f0 / fs * k)).astype(int)
    state, out = 0, []
    for r in raw:
        state = accel_filter(state, int(r))
        out.append(state / 2 ** s)
    settled = np.array(out[1000:])
    gain = (settled.max() - settled.min()) / (2 * amplitude)
    alpha = 2.0 ** -s
    expected = alpha / abs(1 - (1 - alpha) * np.exp(-2j * np.pi * f0 / fs))
    assert 22 < 1 / expected < 24
    assert abs(gain - expected) < 2e-3
