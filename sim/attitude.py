"""Bit-accurate model of the attitude core, its float64 reference, and the exact attitude of an
analytic motion (paper: "Bias Compensation", "Deriving Attitude", "Calculating Attitude").

The core, step by step, as the gateware computes it:

1. **Bias** (eq. 10): the first ``2**b`` rate samples of each axis are summed; the bias is the
   sum shifted by ``b`` with every fraction bit kept, so a corrected rate is the exact integer
   ``(rate << b) - sum`` with ``b`` more fraction bits than the sensor's (:func:`correct`).
2. **Increment**: the corrected rates and dt are rounded to the float format and multiplied,
   ``theta_i = float(omega_i) * float(dt)`` (:func:`increments`).
3. **Propagation** (eq. 8): ``C <- C (I + Theta x)``, in the direct form of the paper: each of
   the nine elements is the dot product of a row of ``C`` with a column of ``I + Theta x``,
   three products (the ones and the negated angles are float words like any other) summed
   left to right, ``(t1 + t2) + t3`` (:func:`dcm_step`). Every operation rounds.
4. **Euler** (eq. 9, small angles): roll = C32, pitch = -C31, yaw = C21, rounded to signed fixed
   point with ``angle.frac_bits`` fraction bits (:func:`euler`).

With accelerometer aiding (``Config(aiding="accel")``, beyond the paper, which concludes that
"some aiding will be necessary"), a correction is added to the corrected rates before each
update, in their fixed point: ``omega_i + (qfix_i << shift)``, with ``qfix_i`` the float
correction ``q_i`` times ``2**CORRECTION_SHIFT`` rounded to the angles' fixed point, so in
steps of ``2**-(angle.frac_bits + 4)`` rad/s and saturating at 1/8 rad/s with Q2.14 angles
(:data:`hdl.params.CORRECTION_SHIFT`). After the update (and its renormalisation, if due)
``q`` is formed from the new matrix and the update's accelerometer words
(:func:`aiding_step`), a PI controller on the gravity error of Premerlani and Bizard's DCM,
Mahony's filter and ArduPilot's ``AP_AHRS_DCM::drift_correction``:

* the accelerometer words low-passed in fixed point, ``a_i += ((raw_i << 4) - a_i) >> 4``
  (:func:`hdl.params.accel_filter`: 4 fraction bits, from zero), then
  ``f_i = float(a_i) * s``: specific force in g, ``s`` = AccelGainScale / 32 768 000 rounded
  to the format (GX1 protocol); body axes x forward, y right, z down, so a level sensor at
  rest reads ``(0, 0, -1)`` g;
* the error between measured gravity ``-f`` and the matrix's, its bottom row
  ``c3 = (C31, C32, C33)``: ``e = -f x c3 = c3 x f``, i.e. ``e0 = C32 f2 - C33 f1``,
  ``e1 = C33 f0 - C31 f2``, ``e2 = C31 f1 - C32 f0`` (normalised by g: ``f`` is in g);
* the acceleration gate ``wa = clamp(1 - (k/2) |1 - n2|, 0, 1)``, ``n2 = (f0 f0 + f1 f1) +
  f2 f2``: the ArduIMU's ``clamp(1 - k | 1 - |a|/g |, 0, 1)`` with ``|1 - |a|/g|`` taken as
  ``|1 - |a|**2/g**2| / 2`` (equal to first order, no square root; 0.22 for 0.2 at 1.2 g);
* the innovation gate ``we = clamp((1 - f) - K m, 0, 1) + f``, ``m = (e0 e0 + e1 e1) +
  e2 e2``, from 1 at no error down to its floor ``f`` (:data:`hdl.params.INNOVATION_FLOOR`)
  from ``|e| = sqrt((1 - f) / K)`` on: a multirotor's accelerometer reads its thrust, so a
  sustained horizontal acceleration shows as a tilt at nearly 1 g, which only the size of
  the disagreement gives away; ``w = wa * we``;
* ``kidt = ki * dt``; ``wp = w * kp``; ``widt = w * kidt``;
* ``I_i = limit(I_i + widt * e_i)``, held within +-2**INTEGRAL_LIMIT_EXP rad/s (its sign
  kept; :data:`hdl.params.INTEGRAL_LIMIT_EXP`), and ``q_i = wp * e_i + I_i``.

Yaw is not corrected beyond what the gravity error gives (the paper: the magnetometer is not
to be trusted near the motors' currents).

Every function works on numpy arrays with any leading batch shape, so that many runs (formats
aside) go at once. The float arithmetic is :mod:`sim.fpmodel`'s; nothing here is taken from
the gateware.
"""

from functools import cache

import numpy as np

# Eq. 10 and the fixed-point formats are generator parameters: they live with the gateware.
from hdl.formats import FixedFormat
from hdl.params import (DEFAULT_SAMPLE_RATE, DEFAULT_INIT_PERIOD, bias_bits, modified_init_period,
                        corrected_format, dt_format, accel_scale, DEFAULT_ACCEL_GAIN_SCALE,
                        DEFAULT_AIDING_GAINS, Gain, CORRECTION_SHIFT, INTEGRAL_LIMIT_EXP,
                        INNOVATION_FLOOR,
                        correction_shift,
                        ACCEL_FILTER_SHIFT, accel_filter)
from sim import fpmodel


__all__ = ["DEFAULT_SAMPLE_RATE", "DEFAULT_INIT_PERIOD", "bias_bits", "modified_init_period",
           "corrected_format", "dt_format", "correct", "identity", "increments", "dcm_step",
           "renormalize", "propagate", "euler", "EULER_INDEX", "reference_propagate", "Motion",
           "fig7_motion", "FIG7_FAMILY", "fig7_like_motion", "fig7_ensemble", "dcm_from_euler",
           "ACCEL_RAW", "aiding_constants", "accel_g", "aiding_step", "propagate_aided"]


def correct(rates, b):
    """Bias compensation of eq. 10 on sensor-interface rates ``rates`` (integers, shape
    ``(n, 3)``): ``(sum, corrected)`` with ``sum`` the exact sums of the first ``2**b`` samples
    and ``corrected = (rates[2**b:] << b) - sum``, the corrected rates with ``b`` more fraction
    bits. Raises ValueError if there are fewer than ``2**b`` samples."""
    rates = np.asarray(rates, np.int64)
    n = 1 << b
    if len(rates) < n:
        raise ValueError(f"rates must hold at least 2**b = {n} samples, not {len(rates)}")
    total = rates[:n].sum(axis=0)
    return total, (rates[n:] << b) - total


def identity(fmt):
    """The identity matrix as nine words, row by row."""
    return fpmodel.encode(fmt, np.eye(3).ravel())


def increments(fmt, rate_fixed, dt_fixed, corrected, dt):
    """``theta = float(omega) * float(dt)`` per axis: words of shape ``(..., 3)`` from corrected
    rates ``(..., 3)`` of format ``rate_fixed`` and dt ``(...)`` of format ``dt_fixed``."""
    omega = fpmodel.from_fixed(fmt, rate_fixed, corrected)
    dtf = fpmodel.from_fixed(fmt, dt_fixed, dt)
    return fpmodel.mul(fmt, omega, np.asarray(dtf)[..., None])


@cache
def _one(fmt):
    return fpmodel.encode(fmt, 1.0)


def _neg(fmt, words):
    return np.asarray(words, np.uint64) ^ np.uint64(1 << (fmt.width - 1))


def dcm_step(fmt, c, theta):
    """One update of eq. 8, ``C (I + Theta x)``, in the paper's direct form (module docstring):
    ``c`` words ``(..., 9)`` row by row, ``theta`` words ``(..., 3)``."""
    c = np.asarray(c, np.uint64)
    tx, ty, tz = (np.asarray(theta, np.uint64)[..., k] for k in range(3))
    one = np.broadcast_to(_one(fmt), tx.shape)
    # I + Theta x (eq. 7, with Theta = omega dt): columns j of [[1, -tz, ty], [tz, 1, -tx],
    # [-ty, tx, 1]], element (i, j) at [..., i, j].
    m = np.stack([np.stack([one, _neg(fmt, tz), ty], -1),
                  np.stack([tz, one, _neg(fmt, tx)], -1),
                  np.stack([_neg(fmt, ty), tx, one], -1)], -2)
    rows = c.reshape(c.shape[:-1] + (3, 3))
    # t[..., r, j, i] = C[r, i] * M[i, j]
    t = fpmodel.mul(fmt, rows[..., :, None, :], np.swapaxes(m, -1, -2)[..., None, :, :])
    s = fpmodel.add(fmt, fpmodel.add(fmt, t[..., 0], t[..., 1]), t[..., 2])
    return s.reshape(c.shape)


def renormalize(fmt, c):
    """Premerlani and Bizard's orthogonality correction (beyond the paper), in this order of
    float operations on the rows X, Y, Z of ``c`` (words ``(..., 9)``):

    * ``e = (x0 y0 + x1 y1) + x2 y2`` and ``h = e * 0.5``;
    * per element, ``x_i' = x_i - h y_i`` and ``y_i' = y_i - h x_i`` (from the old rows);
    * ``Z' = X' x Y'``: ``z0 = x1 y2 - x2 y1``, ``z1 = x2 y0 - x0 y2``, ``z2 = x0 y1 - x1 y0``;
    * each row R scaled by ``s = (3 - ((r0 r0 + r1 r1) + r2 r2)) * 0.5``: ``r_i s``.
    """
    mul, add, sub = (lambda a, b, f=f: f(fmt, a, b) for f in (fpmodel.mul, fpmodel.add,
                                                             fpmodel.sub))
    c = np.asarray(c, np.uint64)
    rows = c.reshape(c.shape[:-1] + (3, 3))
    x, y = rows[..., 0, :], rows[..., 1, :]
    half, three = fpmodel.encode(fmt, 0.5), fpmodel.encode(fmt, 3.0)
    # The same operations on the three elements of a row at once.
    xy = mul(x, y)
    h = mul(add(add(xy[..., 0], xy[..., 1]), xy[..., 2]), half)[..., None]
    x, y = sub(x, mul(h, y)), sub(y, mul(h, x))
    after, before = [1, 2, 0], [2, 0, 1]          # z_i = x_(i+1) y_(i+2) - x_(i+2) y_(i+1)
    z = sub(mul(x[..., after], y[..., before]), mul(x[..., before], y[..., after]))
    r = np.stack([x, y, z], -2)
    squares = mul(r, r)
    n = add(add(squares[..., 0], squares[..., 1]), squares[..., 2])
    scale = mul(sub(three, n), half)[..., None]
    return mul(r, scale).reshape(c.shape)


def propagate(fmt, theta, c0=None, *, renormalize_every=0):
    """The matrices after each update: words ``(n, ..., 9)`` from increments ``(n, ..., 3)``,
    starting from ``c0`` (default the identity: a level start). With ``renormalize_every=N``
    the matrix is renormalised (:func:`renormalize`) after every N-th update."""
    theta = np.asarray(theta, np.uint64)
    c = identity(fmt) if c0 is None else np.asarray(c0, np.uint64)
    c = np.broadcast_to(c, theta.shape[1:-1] + (9,))
    out = np.empty(theta.shape[:-1] + (9,), np.uint64)
    for k in range(len(theta)):
        c = dcm_step(fmt, c, theta[k])
        if renormalize_every and (k + 1) % renormalize_every == 0:
            c = renormalize(fmt, c)
        out[k] = c
    return out


#: The filtered accelerometer words: signed 16-bit counts with the filter's fraction bits.
ACCEL_RAW = FixedFormat(16, ACCEL_FILTER_SHIFT)


def aiding_constants(fmt, gains=DEFAULT_AIDING_GAINS, accel_gain_scale=DEFAULT_ACCEL_GAIN_SCALE):
    """The aiding's constant words: ``scale`` (g per count, rounded), ``gate`` (k / 2),
    ``kp``, ``ki``, ``innovation`` (K), ``floor`` and ``span`` (the innovation gate's least
    weight f and 1 - f), ``one`` and ``sixteen`` (``2**CORRECTION_SHIFT``). Raises
    ValueError if a gain or f is not exactly a word of ``fmt``."""
    words = {"scale": int(fpmodel.encode(fmt, float(accel_scale(accel_gain_scale))))}
    gate = Gain(gains.gate.alpha, gains.gate.beta - 1) if gains.gate.alpha else gains.gate
    for name, value in (("gate", gate.value), ("kp", gains.kp.value), ("ki", gains.ki.value),
                        ("innovation", gains.innovation.value), ("floor", INNOVATION_FLOOR),
                        ("span", 1 - INNOVATION_FLOOR)):
        value = float(value)
        word = int(fpmodel.encode(fmt, value))
        if float(fpmodel.decode(fmt, word)) != value:
            raise ValueError(f"aiding gain {name} {value:g} is not exactly a number of "
                             f"{fmt.describe()}")
        words[name] = word
    words["one"] = int(_one(fmt))
    words["sixteen"] = int(fpmodel.encode(fmt, 2.0 ** CORRECTION_SHIFT))
    return words


def accel_g(fmt, raw, accel_gain_scale=DEFAULT_ACCEL_GAIN_SCALE, constants=None):
    """Specific force in g as words ``(..., 3)`` from filtered GX1 accelerometer counts
    ``raw`` (:data:`ACCEL_RAW`): ``float(raw) * s``."""
    s = (constants or aiding_constants(fmt, accel_gain_scale=accel_gain_scale))["scale"]
    return fpmodel.mul(fmt, fpmodel.from_fixed(fmt, ACCEL_RAW, raw), np.uint64(s))


def _clamp01(fmt, w):
    """Words clamped to [0, 1]: zero or negative gives +0, above one gives one."""
    v = fpmodel.decode(fmt, w)
    return np.where(v <= 0, np.uint64(0), np.where(v > 1, _one(fmt), w)).astype(np.uint64)


def _limit(fmt, x):
    """The integral's words held within +-2**INTEGRAL_LIMIT_EXP, their signs kept."""
    bound = 2.0 ** INTEGRAL_LIMIT_EXP
    v = fpmodel.decode(fmt, x)
    held = fpmodel.encode(fmt, np.where(v < 0, -bound, bound))
    return np.where(np.abs(v) > bound, held, x).astype(np.uint64)


def integral_limited(fmt, integral):
    """Whether each integral ``(..., 3)`` is at its limit on some axis."""
    return (np.abs(fpmodel.decode(fmt, integral)) >= 2.0 ** INTEGRAL_LIMIT_EXP).any(-1)


def aiding_step(fmt, constants, c, f, dtf, integral):
    """The drift correction after an update (module docstring): from the matrix ``c``
    ``(..., 9)``, the specific force ``f`` ``(..., 3)`` in g, the update's ``float(dt)``
    ``dtf`` ``(...)`` and the integral ``(..., 3)``, returns ``(q, integral, w)``: the
    correction for the next update's rates, the new integral and the gate's weight."""
    mul, add, sub = (lambda a, b, g=g: g(fmt, a, b) for g in (fpmodel.mul, fpmodel.add,
                                                             fpmodel.sub))
    k = {name: np.uint64(w) for name, w in constants.items()}
    c, f = np.asarray(c, np.uint64), np.asarray(f, np.uint64)
    c31, c32, c33 = c[..., 6], c[..., 7], c[..., 8]
    e = np.stack([sub(mul(c32, f[..., 2]), mul(c33, f[..., 1])),
                  sub(mul(c33, f[..., 0]), mul(c31, f[..., 2])),
                  sub(mul(c31, f[..., 1]), mul(c32, f[..., 0]))], -1)
    sq = mul(f, f)
    n2 = add(add(sq[..., 0], sq[..., 1]), sq[..., 2])
    d = sub(k["one"], n2) & np.uint64((1 << (fmt.width - 1)) - 1)         # |1 - n2|
    wa = _clamp01(fmt, sub(k["one"], mul(d, k["gate"])))
    se = mul(e, e)
    m = add(add(se[..., 0], se[..., 1]), se[..., 2])                      # |e|**2
    we = add(_clamp01(fmt, sub(k["span"], mul(m, k["innovation"]))), k["floor"])
    w = mul(wa, we)
    kidt = mul(np.asarray(dtf, np.uint64), k["ki"])
    wp, widt = mul(w, k["kp"]), mul(w, kidt)
    integral = _limit(fmt, add(np.asarray(integral, np.uint64), mul(widt[..., None], e)))
    q = add(mul(wp[..., None], e), integral)
    return q, integral, w


def propagate_aided(fmt, rate_fixed, dt_fixed, corrected, dt, accel, *,
                    gains=DEFAULT_AIDING_GAINS, accel_gain_scale=DEFAULT_ACCEL_GAIN_SCALE,
                    angle=FixedFormat(2, 14), c0=None, renormalize_every=0):
    """The aided core from corrected rates ``(n, ..., 3)``, dt ``(n, ...)`` and accelerometer
    counts ``(n, ..., 3)``: ``(c, qfix, integral, w)`` after each update, the matrices
    ``(n, ..., 9)``, the fixed-point corrections (``angle`` words, ``2**-CORRECTION_SHIFT``
    rad/s each) and the integrals ``(n, ..., 3)`` and the weights ``(n, ...)``. The
    correction and the integral start at zero."""
    k = aiding_constants(fmt, gains, accel_gain_scale)
    shift = correction_shift(rate_fixed, angle)
    corrected = np.asarray(corrected, np.int64)
    dtf = np.asarray(fpmodel.from_fixed(fmt, dt_fixed, dt), np.uint64)
    accel = np.asarray(accel, np.int64)
    filtered = np.zeros(accel.shape[1:], np.int64)
    c = identity(fmt) if c0 is None else np.asarray(c0, np.uint64)
    c = np.broadcast_to(c, corrected.shape[1:-1] + (9,))
    qfix = np.zeros(corrected.shape[1:], np.int64)
    integral = np.zeros(corrected.shape[1:], np.uint64)
    out_c = np.empty(corrected.shape[:-1] + (9,), np.uint64)
    out_q, out_i = np.empty(corrected.shape, np.int64), np.empty(corrected.shape, np.uint64)
    out_w = np.empty(corrected.shape[:-1], np.uint64)
    for j in range(len(corrected)):
        omega = fpmodel.from_fixed(fmt, rate_fixed, corrected[j] + (qfix << shift))
        c = dcm_step(fmt, c, fpmodel.mul(fmt, omega, dtf[j][..., None]))
        if renormalize_every and (j + 1) % renormalize_every == 0:
            c = renormalize(fmt, c)
        filtered = accel_filter(filtered, accel[j])
        q, integral, w = aiding_step(fmt, k, c, accel_g(fmt, filtered, constants=k), dtf[j],
                                     integral)
        qfix = fpmodel.to_fixed(fmt, angle, fpmodel.mul(fmt, q, np.uint64(k["sixteen"])))
        out_c[j], out_q[j], out_i[j], out_w[j] = c, qfix, integral, w
    return out_c, out_q, out_i, out_w


#: The elements eq. 9 reads with small angles: roll C32, pitch -C31, yaw C21 (row-major).
EULER_INDEX = {"roll": 7, "pitch": 6, "yaw": 3}


def euler(fmt, angle, c):
    """Roll, pitch and yaw (small-angle eq. 9) as signed fixed point ``angle``, shape
    ``(..., 3)``, from matrices ``(..., 9)``."""
    c = np.asarray(c, np.uint64)
    words = np.stack([c[..., EULER_INDEX["roll"]], _neg(fmt, c[..., EULER_INDEX["pitch"]]),
                      c[..., EULER_INDEX["yaw"]]], -1)
    return fpmodel.to_fixed(fmt, angle, words)


def reference_propagate(theta, c0=None):
    """The same first-order algorithm in float64: matrices ``(n, 3, 3)`` from increments
    ``(n, 3)`` in radians."""
    theta = np.asarray(theta, np.float64)
    c = np.eye(3) if c0 is None else np.array(c0, np.float64)
    out = np.empty((len(theta), 3, 3))
    for k, (x, y, z) in enumerate(theta):
        c = c @ np.array([[1.0, -z, y], [z, 1.0, -x], [-y, x, 1.0]])
        out[k] = c
    return out


def dcm_from_euler(roll, pitch, yaw):
    """Eq. 5: the direction cosine matrices ``(..., 3, 3)`` of yaw-pitch-roll Euler angles."""
    cf, sf = np.cos(roll), np.sin(roll)
    ct, st = np.cos(pitch), np.sin(pitch)
    cp, sp = np.cos(yaw), np.sin(yaw)
    return np.stack([
        np.stack([ct * cp, -cf * sp + sf * st * cp, sf * sp + cf * st * cp], -1),
        np.stack([ct * sp, cf * cp + sf * st * sp, -sf * cp + cf * st * sp], -1),
        np.stack([-st, sf * ct, cf * ct], -1)], -2)


class Motion:
    """A smooth analytic rotation given by its Euler angles: each a function of time returning
    ``(angle, rate of change)`` in radians and rad/s. Its body rates (the gyro's truth) follow
    exactly from the Euler kinematics, and its attitude from eq. 5, so a propagated matrix can
    be compared with the true attitude at every sample, without numerical integration."""

    def __init__(self, roll, pitch, yaw):
        self._angles = (roll, pitch, yaw)

    def angles(self, t):
        """Euler angles ``(..., 3)`` at times ``t``."""
        return np.stack([f(np.asarray(t, np.float64))[0] for f in self._angles], -1)

    def body_rates(self, t):
        """Body angular rates p, q, r ``(..., 3)`` in rad/s at times ``t``:
        p = dphi - dpsi sin(theta), q = dtheta cos(phi) + dpsi sin(phi) cos(theta),
        r = -dtheta sin(phi) + dpsi cos(phi) cos(theta)."""
        t = np.asarray(t, np.float64)
        (phi, dphi), (th, dth), (_, dpsi) = (f(t) for f in self._angles)
        return np.stack([dphi - dpsi * np.sin(th),
                         dth * np.cos(phi) + dpsi * np.sin(phi) * np.cos(th),
                         -dth * np.sin(phi) + dpsi * np.cos(phi) * np.cos(th)], -1)

    def attitude(self, t):
        """The true direction cosine matrices ``(..., 3, 3)`` at times ``t``."""
        a = self.angles(t)
        return dcm_from_euler(a[..., 0], a[..., 1], a[..., 2])


def _doublet(start, length, amplitude):
    """A smooth doublet of the angle: out to +amplitude, through to -amplitude and back to zero
    over ``length`` seconds from ``start``, with zero rate at both ends."""
    def f(t):
        s = np.clip((t - start) / length, 0.0, 1.0)
        on = (t > start) & (t < start + length)
        w = 2 * np.pi * s
        # g(s) = sin(w) (1 - cos(w)) / 2, scaled so its peak is 1 (at 2 pi / 3: 3 sqrt(3) / 8).
        k = amplitude * 8 / (3 * np.sqrt(3))
        g = k * np.sin(w) * (1 - np.cos(w)) / 2
        dg = k * 2 * np.pi / length * (np.cos(w) * (1 - np.cos(w)) + np.sin(w) ** 2) / 2
        return np.where(on, g, 0.0), np.where(on, dg, 0.0)
    return f


def _oscillation(start, amplitude, frequency, ramp=2.0, phase=0.0):
    """``amplitude sin(2 pi f (t - start) + phase)`` after ``start``, faded in over ``ramp``
    seconds."""
    def f(t):
        u = np.clip((t - start) / ramp, 0.0, 1.0)
        env = u * u * (3 - 2 * u)                         # smoothstep
        denv = np.where((t > start) & (t < start + ramp), 6 * u * (1 - u) / ramp, 0.0)
        w = 2 * np.pi * frequency
        x = np.sin(w * (t - start) + phase)
        dx = w * np.cos(w * (t - start) + phase)
        return amplitude * env * x, amplitude * (denv * x + env * dx)
    return f


def _sum(*fs):
    def f(t):
        parts = [g(t) for g in fs]
        return sum(p[0] for p in parts), sum(p[1] for p in parts)
    return f


def fig7_motion():
    """A motion like the data set of the paper's Fig. 7 ("a series of doublets followed by a
    three-axis oscillation"): 20 degree doublets in roll, pitch and yaw, 4 s each from 2 s,
    then from 20 s an oscillation of all three axes (10, 8 and 30 degrees at 0.5, 0.37 and
    0.23 Hz)."""
    d = np.radians
    return Motion(
        _sum(_doublet(2.0, 4.0, d(20.0)), _oscillation(20.0, d(10.0), 0.5)),
        _sum(_doublet(8.0, 4.0, d(20.0)), _oscillation(20.0, d(8.0), 0.37)),
        _sum(_doublet(14.0, 4.0, d(20.0)), _oscillation(20.0, d(30.0), 0.23)))


#: The ranges of :func:`fig7_like_motion`'s draws, each uniform. The paper says of its data set
#: only that it was "brief" and "collected as the inertial sensor was subjected to a series of
#: doublets followed by a three-axis oscillation" ("Calculating Attitude"); it gives no times,
#: amplitudes or frequencies. So the family keeps that shape (one doublet per axis, in a random
#: order, then all three axes oscillating at once) and spreads its numbers around
#: :func:`fig7_motion`'s (4 s, 20 degree doublets; 8-30 degrees at 0.23-0.5 Hz): amplitudes
#: of 5-30 degrees, about the flight envelope's eight ("pitch and roll angles are controlled to
#: be less than eight degrees") and well beyond it, as a sensor moved by hand goes, and
#: frequencies of 0.1-0.8 Hz. The body rates stay below 4.6 rad/s, inside the GX1's rate word
#: (32 767 counts of 2.6e-4 rad/s, 8.5 rad/s). Seconds, degrees, Hz and radians.
FIG7_FAMILY = {
    "first_doublet_s": (1.0, 3.0),          # the first doublet's start
    "doublet_length_s": (3.0, 5.0),         # out, through and back, one axis
    "doublet_gap_s": (0.5, 2.0),            # between doublets
    "doublet_amplitude_deg": (8.0, 30.0),   # peak, either sign
    "oscillation_delay_s": (1.0, 3.0),      # from the last doublet's end
    "oscillation_amplitude_deg": (5.0, 30.0),
    "oscillation_frequency_hz": (0.1, 0.8),
    "oscillation_phase_rad": (0.0, 2 * np.pi),
}


def fig7_like_motion(seed):
    """One motion of the family :data:`FIG7_FAMILY` describes, drawn from ``seed`` (anything
    ``numpy.random.default_rng`` takes): a doublet on each of roll, pitch and yaw in a random
    order, then a three-axis oscillation, each with its own times, amplitudes, frequencies and
    phases. The draws are in ``motion.parameters``: per axis (roll, pitch, yaw) the doublet's
    ``(start, length, amplitude)`` and the oscillation's ``(amplitude, frequency, phase)``,
    and the oscillation's ``start``; angles in radians."""
    rng = np.random.default_rng(seed)
    r = FIG7_FAMILY

    def draw(name):
        return float(rng.uniform(*r[name]))

    doublets = [None] * 3
    start = draw("first_doublet_s")
    for k, axis in enumerate(rng.permutation(3)):
        if k:
            start += draw("doublet_gap_s")
        length = draw("doublet_length_s")
        amplitude = np.radians(draw("doublet_amplitude_deg")) * rng.choice((-1.0, 1.0))
        doublets[axis] = (start, length, float(amplitude))
        start += length
    start += draw("oscillation_delay_s")
    oscillations = [(float(np.radians(draw("oscillation_amplitude_deg"))),
                     draw("oscillation_frequency_hz"), draw("oscillation_phase_rad"))
                    for _ in range(3)]
    motion = Motion(*(_sum(_doublet(*d), _oscillation(start, a, f, phase=p))
                      for d, (a, f, p) in zip(doublets, oscillations)))
    motion.parameters = {"doublets": doublets, "oscillations": oscillations,
                         "oscillation_start": start}
    return motion


def fig7_ensemble(count, seed=0):
    """``count`` motions of :func:`fig7_like_motion`, the k-th drawn from ``(seed, k)``: a
    larger ensemble of the same seed begins with the smaller one's motions."""
    return [fig7_like_motion((seed, k)) for k in range(count)]
