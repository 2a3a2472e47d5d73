"""A compiled twin of the bit-accurate attitude model, for long single runs and the closed loop.

:mod:`sim.attitude` on :mod:`sim.fpmodel` is the golden model: vectorised numpy, fast when many
runs go at once, but one update of one run costs some 40 small numpy operations per float
operation, about 8x real time at 333 Hz. The closed loop and the long studies need one run
fast, so this module computes exactly the same thing with scalar integer arithmetic compiled by
numba: the same rounding method as :mod:`sim.fpmodel` (an exact sum over ``man_bits + 3``
extra places with a sticky bit beyond, an exact product, one rounding routine), the same order
of operations as :mod:`sim.attitude` (direct form, ``(t1 + t2) + t3``, renormalisation,
eq. 9 with small angles). It is not the reference: tests/test_fastcore.py checks it against
:mod:`sim.fpmodel` operation by operation (random and corner words, several formats, both
rounding modes) and against :mod:`sim.attitude` over whole runs.
"""

import math

import numpy as np
from numba import njit

from hdl.formats import check_float_format, check_fixed_format, check_int
from hdl.params import (DEFAULT_AIDING_GAINS, DEFAULT_ACCEL_GAIN_SCALE, ACCEL_FILTER_SHIFT,
                        INTEGRAL_LIMIT_EXP, accel_filter, correction_shift)
from sim import attitude, fpmodel


__all__ = ["add", "mul", "from_fixed", "to_fixed", "run_core", "CoreStepper",
           "AidedCoreStepper", "run_aided", "ControlStepper"]


def _spec(fmt):
    """The format as the compiled code takes it: (exp_bits, man_bits, nearest_even)."""
    check_float_format(fmt)
    return fmt.exp_bits, fmt.man_bits, fmt.rounding == "nearest_even"


@njit(cache=True)
def _bit_length(x):
    if x <= 0:
        return 0
    n = math.frexp(float(x))[1]
    # The float can round up to the next power of two; the comparison corrects that.
    if x < (np.int64(1) << (n - 1)):
        n -= 1
    return n


@njit(cache=True)
def _unpack(e, p, word):
    f = p - 1
    sign = (word >> (e + f)) & 1
    exp = (word >> f) & ((1 << e) - 1)
    mant = 0 if exp == 0 else (word & ((1 << f) - 1)) | (1 << f)
    return sign, exp, mant


@njit(cache=True)
def _round_pack(e, p, rne, sign, mant, scale, sticky, zero_sign):
    """Round ``(-1)**sign * (mant + d) * 2**scale``, ``0 <= d < 1``, ``d > 0`` iff ``sticky``:
    ``(word, overflow, underflow)``."""
    f = p - 1
    bias = (1 << (e - 1)) - 1
    max_exp = (1 << e) - 1
    shift = _bit_length(mant) - p                 # bits dropped by rounding
    if shift >= 0:
        q = mant >> shift
        if rne and shift > 0:
            dropped = mant & ((np.int64(1) << shift) - 1)
            half = np.int64(1) << (shift - 1)
            if dropped > half or (dropped == half and (sticky or (q & 1) == 1)):
                q += 1
    else:
        q = mant << (-shift)
    carry = q >> p                                # rounding carried into a new bit
    q >>= carry
    exp = scale + shift + carry + (p - 1) + bias
    is_zero = mant == 0 and not sticky
    overflow = not is_zero and exp > max_exp
    underflow = not is_zero and exp < 1
    frac = q & ((1 << f) - 1)
    if overflow:
        exp, frac = max_exp, (1 << f) - 1
    if is_zero or underflow:
        exp, frac = 0, 0
    s = zero_sign if is_zero else sign
    return (s << (e + f)) | (exp << f) | frac, overflow, underflow


@njit(cache=True)
def _add(e, p, rne, a, b):
    f = p - 1
    bias = (1 << (e - 1)) - 1
    sa, ea, ma = _unpack(e, p, a)
    sb, eb, mb = _unpack(e, p, b)
    if ea > eb or (ea == eb and ma >= mb):        # order by magnitude: |x| >= |y|
        sx, ex, mx, sy, ey, my = sa, ea, ma, sb, eb, mb
    else:
        sx, ex, mx, sy, ey, my = sb, eb, mb, sa, ea, ma
    window = p + 3
    d = 0 if my == 0 else ex - ey
    sticky = False
    if d <= window:
        y = my << (window - d)
    else:
        far = min(d - window, 62)
        y = my >> far
        sticky = (my & ((np.int64(1) << far) - 1)) != 0
    x = mx << window
    if sx != sy:
        mant = x - y - (1 if sticky else 0)
    else:
        mant = x + y
    return _round_pack(e, p, rne, sx, mant, ex - bias - f - window, sticky, sa & sb)


@njit(cache=True)
def _mul(e, p, rne, a, b):
    f = p - 1
    bias = (1 << (e - 1)) - 1
    sa, ea, ma = _unpack(e, p, a)
    sb, eb, mb = _unpack(e, p, b)
    sign = sa ^ sb
    return _round_pack(e, p, rne, sign, ma * mb, ea + eb - 2 * (bias + f), False, sign)


@njit(cache=True)
def _from_fixed(e, p, rne, frac_bits, v):
    return _round_pack(e, p, rne, 1 if v < 0 else 0, abs(v), -frac_bits, False, 0)


@njit(cache=True)
def _to_fixed(e, p, rne, width, frac_bits, word):
    f = p - 1
    bias = (1 << (e - 1)) - 1
    sign, exp, mant = _unpack(e, p, word)
    shift = exp - bias - f + frac_bits           # value * 2**frac_bits = mant * 2**shift
    too_big = mant != 0 and _bit_length(mant) + shift > width
    if shift >= 0:
        q = mant << min(shift, 62 - p)
    else:
        right = min(-shift, 62)
        q = mant >> right
        if rne:
            dropped = mant & ((np.int64(1) << right) - 1)
            half = np.int64(1) << max(right - 1, 0)
            if dropped > half or (dropped == half and (q & 1) == 1):
                q += 1
    limit = (np.int64(1) << (width - 1)) - (0 if sign else 1)
    saturated = too_big or q > limit
    if saturated:
        q = limit
    return -q if sign else q, saturated


@njit(cache=True)
def _vector(op, e, p, rne, a, b):
    out = np.empty(len(a), np.int64)
    ov = np.empty(len(a), np.bool_)
    uf = np.empty(len(a), np.bool_)
    for k in range(len(a)):
        if op == 0:
            out[k], ov[k], uf[k] = _add(e, p, rne, a[k], b[k])
        else:
            out[k], ov[k], uf[k] = _mul(e, p, rne, a[k], b[k])
    return out, ov, uf


def _words(fmt, words):
    # fpmodel's checks (words fit the format), then int64 for the compiled code.
    fpmodel.decode(fmt, words)
    return np.ascontiguousarray(np.asarray(words, np.uint64).astype(np.int64).ravel())


def _binary(op, fmt, a, b):
    a, b = np.broadcast_arrays(np.asarray(a, np.uint64), np.asarray(b, np.uint64))
    out, ov, uf = _vector(op, *_spec(fmt), _words(fmt, a), _words(fmt, b))
    return (out.astype(np.uint64).reshape(a.shape), ov.reshape(a.shape), uf.reshape(a.shape))


def add(fmt, a, b):
    """``(words, overflow, underflow)`` of ``a + b``, as :func:`sim.fpmodel.add` with flags."""
    return _binary(0, fmt, a, b)


def mul(fmt, a, b):
    """``(words, overflow, underflow)`` of ``a * b``, as :func:`sim.fpmodel.mul` with flags."""
    return _binary(1, fmt, a, b)


@njit(cache=True)
def _from_fixed_vector(e, p, rne, frac_bits, v):
    out = np.empty(len(v), np.int64)
    ov = np.empty(len(v), np.bool_)
    uf = np.empty(len(v), np.bool_)
    for k in range(len(v)):
        out[k], ov[k], uf[k] = _from_fixed(e, p, rne, frac_bits, v[k])
    return out, ov, uf


@njit(cache=True)
def _to_fixed_vector(e, p, rne, width, frac_bits, words):
    out = np.empty(len(words), np.int64)
    sat = np.empty(len(words), np.bool_)
    for k in range(len(words)):
        out[k], sat[k] = _to_fixed(e, p, rne, width, frac_bits, words[k])
    return out, sat


def from_fixed(fmt, fixed, ints):
    """``(words, overflow, underflow)``, as :func:`sim.fpmodel.from_fixed` with flags."""
    check_fixed_format(fixed)
    v = np.asarray(ints, np.int64)
    fpmodel.from_fixed(fmt, fixed, v.ravel()[:0])               # its checks
    if np.any((v < fixed.min_int) | (v > fixed.max_int)):
        raise ValueError(f"ints must fit {fixed.describe()}, not "
                         f"{int(v[(v < fixed.min_int) | (v > fixed.max_int)].flat[0])}")
    out, ov, uf = _from_fixed_vector(*_spec(fmt), fixed.frac_bits, np.ascontiguousarray(v.ravel()))
    return out.astype(np.uint64).reshape(v.shape), ov.reshape(v.shape), uf.reshape(v.shape)


def to_fixed(fmt, fixed, words):
    """``(ints, saturated)``, as :func:`sim.fpmodel.to_fixed` with flags."""
    check_fixed_format(fixed)
    shape = np.shape(words)
    out, sat = _to_fixed_vector(*_spec(fmt), fixed.width, fixed.frac_bits, _words(fmt, words))
    return out.reshape(shape), sat.reshape(shape)


@njit(cache=True)
def _run(e, p, rne, rate_frac, dt_frac, a_width, a_frac, corrected, dt, every, c0,
         one, half, three, mats, angles, overflow, saturated):
    neg = np.int64(1) << (e + p - 1)             # the sign bit
    c = c0.copy()
    t = np.empty(9, np.int64)
    m = np.empty(9, np.int64)
    for k in range(len(dt)):
        ov = False
        # Increments: theta = float(omega) * float(dt).
        dtf, o1, _ = _from_fixed(e, p, rne, dt_frac, dt[k])
        ov |= o1
        theta = np.empty(3, np.int64)
        for i in range(3):
            w, o1, _ = _from_fixed(e, p, rne, rate_frac, corrected[k, i])
            theta[i], o2, _ = _mul(e, p, rne, w, dtf)
            ov |= o1 | o2
        tx, ty, tz = theta[0], theta[1], theta[2]
        # I + Theta x, row-major: [[1, -tz, ty], [tz, 1, -tx], [-ty, tx, 1]] (eq. 7).
        m[0], m[1], m[2] = one, tz ^ neg, ty
        m[3], m[4], m[5] = tz, one, tx ^ neg
        m[6], m[7], m[8] = ty ^ neg, tx, one
        # C (I + Theta x) in the direct form, (t1 + t2) + t3 (eq. 8).
        for r in range(3):
            for j in range(3):
                p0, o0, _ = _mul(e, p, rne, c[3 * r], m[j])
                p1, o1, _ = _mul(e, p, rne, c[3 * r + 1], m[3 + j])
                p2, o2, _ = _mul(e, p, rne, c[3 * r + 2], m[6 + j])
                s, o3, _ = _add(e, p, rne, p0, p1)
                t[3 * r + j], o4, _ = _add(e, p, rne, s, p2)
                ov |= o0 | o1 | o2 | o3 | o4
        c[:] = t
        if every and (k + 1) % every == 0:
            ov |= _renormalize(e, p, rne, c, half, three, neg)
        mats[k] = c
        # Eq. 9 with small angles: roll C32, pitch -C31, yaw C21.
        sat = False
        for i, (index, flip) in enumerate(((7, 0), (6, 1), (3, 0))):
            angles[k, i], s1 = _to_fixed(e, p, rne, a_width, a_frac,
                                         c[index] ^ (neg if flip else 0))
            sat |= s1
        overflow[k], saturated[k] = ov, sat


@njit(cache=True)
def _renormalize(e, p, rne, c, half, three, neg):
    """In place, in :func:`sim.attitude.renormalize`'s order; whether any operation
    overflowed."""
    ov = False
    x0, x1, x2, y0, y1, y2 = c[0], c[1], c[2], c[3], c[4], c[5]
    a, o1, _ = _mul(e, p, rne, x0, y0)
    b, o2, _ = _mul(e, p, rne, x1, y1)
    s, o3, _ = _add(e, p, rne, a, b)
    b, o4, _ = _mul(e, p, rne, x2, y2)
    s, o5, _ = _add(e, p, rne, s, b)
    h, o6, _ = _mul(e, p, rne, s, half)
    ov |= o1 | o2 | o3 | o4 | o5 | o6
    for i in range(3):
        hy, o1, _ = _mul(e, p, rne, h, c[3 + i])
        c[i], o2, _ = _add(e, p, rne, (x0, x1, x2)[i], hy ^ neg)
        hx, o3, _ = _mul(e, p, rne, h, (x0, x1, x2)[i])
        c[3 + i], o4, _ = _add(e, p, rne, (y0, y1, y2)[i], hx ^ neg)
        ov |= o1 | o2 | o3 | o4
    for z, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):          # Z = X x Y
        u, o1, _ = _mul(e, p, rne, c[i], c[3 + j])
        v, o2, _ = _mul(e, p, rne, c[j], c[3 + i])
        c[6 + z], o3, _ = _add(e, p, rne, u, v ^ neg)
        ov |= o1 | o2 | o3
    for base in (0, 3, 6):                                         # R *= (3 - |R|^2) / 2
        q0, o1, _ = _mul(e, p, rne, c[base], c[base])
        q1, o2, _ = _mul(e, p, rne, c[base + 1], c[base + 1])
        n, o3, _ = _add(e, p, rne, q0, q1)
        q2, o4, _ = _mul(e, p, rne, c[base + 2], c[base + 2])
        n, o5, _ = _add(e, p, rne, n, q2)
        n, o6, _ = _add(e, p, rne, three, n ^ neg)
        scale, o7, _ = _mul(e, p, rne, n, half)
        ov |= o1 | o2 | o3 | o4 | o5 | o6 | o7
        for i in range(3):
            c[base + i], o1, _ = _mul(e, p, rne, c[base + i], scale)
            ov |= o1
    return ov


def run_core(fmt, rate_fixed, dt_fixed, angle, corrected, dt, *, renormalize_every=0,
             c0=None):
    """The attitude core after the bias summer, one run: from corrected rates ``(n, 3)`` of
    format ``rate_fixed`` and dt ``(n,)`` of format ``dt_fixed`` (integers, as
    :func:`sim.attitude.correct` and the sensor interface give them), starting from the
    matrix ``c0`` (words, default the identity), with a renormalisation after every
    ``renormalize_every``-th update.

    Returns ``(matrices, angles, overflow, saturated)``: the words ``(n, 9)`` after each update
    (what :func:`sim.attitude.propagate` gives), the angles ``(n, 3)`` in ``angle`` (what
    :func:`sim.attitude.euler` gives), and per update whether a float operation saturated and
    whether an angle did.
    """
    check_fixed_format(rate_fixed)
    check_fixed_format(dt_fixed)
    check_fixed_format(angle)
    check_int("renormalize_every", renormalize_every, 0, 1 << 30)
    corrected = np.ascontiguousarray(np.asarray(corrected, np.int64))
    dt = np.ascontiguousarray(np.asarray(dt, np.int64))
    if corrected.ndim != 2 or corrected.shape[1] != 3 or dt.shape != corrected.shape[:1]:
        raise ValueError(f"corrected must have shape (n, 3) and dt (n,), not "
                         f"{corrected.shape} and {dt.shape}")
    # dt is unsigned, as the sensor interface gives it.
    for name, values, fixed, low in (("corrected", corrected, rate_fixed, rate_fixed.min_int),
                                     ("dt", dt, dt_fixed, 0)):
        if values.size and (values.min() < low or values.max() > fixed.max_int):
            raise ValueError(f"{name} must lie in {low}..{fixed.max_int} ({fixed.describe()}),"
                             f" not {int(values.min())}..{int(values.max())}")
    c0 = np.asarray(fpmodel.encode(fmt, np.eye(3).ravel()) if c0 is None else c0, np.uint64)
    if c0.shape != (9,):
        raise ValueError(f"c0 must be nine words, not shape {c0.shape}")
    n = len(dt)
    mats = np.empty((n, 9), np.int64)
    angles = np.empty((n, 3), np.int64)
    overflow, saturated = np.empty(n, np.bool_), np.empty(n, np.bool_)
    one, half, three = (int(fpmodel.encode(fmt, v)) for v in (1.0, 0.5, 3.0))
    _run(*_spec(fmt), rate_fixed.frac_bits, dt_fixed.frac_bits, angle.width, angle.frac_bits,
         corrected, dt, renormalize_every, _words(fmt, c0), one, half, three,
         mats, angles, overflow, saturated)
    return mats.astype(np.uint64), angles, overflow, saturated


class CoreStepper:
    """:func:`run_core` one update at a time, for the closed loop: the same computation
    (the same compiled loop) with the matrix kept between calls.

    ``step(corrected, dt)`` takes one data set's corrected rates (three integers of
    ``rate_fixed``) and dt (of ``dt_fixed``) and returns ``(angles, overflow, saturated)``;
    ``matrix`` holds the words after the last update."""

    def __init__(self, fmt, rate_fixed, dt_fixed, angle, *, renormalize_every=0):
        check_fixed_format(rate_fixed)
        check_fixed_format(dt_fixed)
        check_fixed_format(angle)
        check_int("renormalize_every", renormalize_every, 0, 1 << 30)
        self._spec = _spec(fmt)
        self._formats = (rate_fixed, dt_fixed)
        self._frac = (rate_fixed.frac_bits, dt_fixed.frac_bits, angle.width, angle.frac_bits)
        self._every, self._count = renormalize_every, 0
        self._consts = tuple(int(fpmodel.encode(fmt, v)) for v in (1.0, 0.5, 3.0))
        self._c = _words(fmt, fpmodel.encode(fmt, np.eye(3).ravel()))
        self._corrected = np.empty((1, 3), np.int64)
        self._dt = np.empty(1, np.int64)
        self._mats = np.empty((1, 9), np.int64)
        self._angles = np.empty((1, 3), np.int64)
        self._overflow, self._saturated = np.empty(1, np.bool_), np.empty(1, np.bool_)

    @property
    def matrix(self):
        return self._c.astype(np.uint64)

    def step(self, corrected, dt):
        rate_fixed, dt_fixed = self._formats
        lo, hi = rate_fixed.min_int, rate_fixed.max_int
        x, y, z = corrected
        if not (lo <= x <= hi and lo <= y <= hi and lo <= z <= hi):
            raise ValueError(f"corrected must lie in {lo}..{hi} ({rate_fixed.describe()}), "
                             f"not {tuple(corrected)!r}")
        if not 0 <= dt <= dt_fixed.max_int:
            raise ValueError(f"dt must lie in 0..{dt_fixed.max_int} ({dt_fixed.describe()}), "
                             f"not {dt!r}")
        self._corrected[0] = corrected
        self._dt[0] = dt
        self._count += 1
        due = bool(self._every) and self._count % self._every == 0
        _run(*self._spec, *self._frac, self._corrected, self._dt, 1 if due else 0, self._c,
             *self._consts, self._mats, self._angles, self._overflow, self._saturated)
        self._c[:] = self._mats[0]
        return tuple(self._angles[0].tolist()), bool(self._overflow[0]), \
            bool(self._saturated[0])


@njit(cache=True)
def _clamp01(e, p, w, one):
    """The word ``w`` clamped to [0, 1]: zero or negative gives +0, above one gives one."""
    exp = (w >> (p - 1)) & ((1 << e) - 1)
    if (w >> (e + p - 1)) & 1 or exp == 0:
        return np.int64(0)
    if exp >= (1 << (e - 1)) - 1 and w != one:
        return one
    return w


@njit(cache=True)
def _aid(e, p, rne, a_width, a_frac, c, raw, dtf, integral, scale, gate, kp, ki, innovation,
         floor, span, one, sixteen, qfix):
    """:func:`sim.attitude.aiding_step` on the filtered accelerometer words ``raw`` and the
    correction's conversion, in their order of operations: ``integral`` and ``qfix`` in
    place; returns the weight's word."""
    neg = np.int64(1) << (e + p - 1)
    f = np.empty(3, np.int64)
    for i in range(3):
        x, _, _ = _from_fixed(e, p, rne, ACCEL_FILTER_SHIFT, raw[i])
        f[i], _, _ = _mul(e, p, rne, x, scale)
    err = np.empty(3, np.int64)
    for i, (a, fa, b, fb) in enumerate(((7, 2, 8, 1), (8, 0, 6, 2), (6, 1, 7, 0))):
        u, _, _ = _mul(e, p, rne, c[a], f[fa])
        v, _, _ = _mul(e, p, rne, c[b], f[fb])
        err[i], _, _ = _add(e, p, rne, u, v ^ neg)
    s0, _, _ = _mul(e, p, rne, f[0], f[0])
    s1, _, _ = _mul(e, p, rne, f[1], f[1])
    n2, _, _ = _add(e, p, rne, s0, s1)
    s2, _, _ = _mul(e, p, rne, f[2], f[2])
    n2, _, _ = _add(e, p, rne, n2, s2)
    d, _, _ = _add(e, p, rne, one, n2 ^ neg)
    d &= neg - 1
    t, _, _ = _mul(e, p, rne, d, gate)
    wa, _, _ = _add(e, p, rne, one, t ^ neg)
    wa = _clamp01(e, p, wa, one)
    s0, _, _ = _mul(e, p, rne, err[0], err[0])
    s1, _, _ = _mul(e, p, rne, err[1], err[1])
    m, _, _ = _add(e, p, rne, s0, s1)
    s2, _, _ = _mul(e, p, rne, err[2], err[2])
    m, _, _ = _add(e, p, rne, m, s2)
    t, _, _ = _mul(e, p, rne, m, innovation)
    we, _, _ = _add(e, p, rne, span, t ^ neg)
    we, _, _ = _add(e, p, rne, _clamp01(e, p, we, one), floor)
    w, _, _ = _mul(e, p, rne, wa, we)
    kidt, _, _ = _mul(e, p, rne, dtf, ki)
    wp, _, _ = _mul(e, p, rne, w, kp)
    widt, _, _ = _mul(e, p, rne, w, kidt)
    limit = (1 << (e - 1)) - 1 + INTEGRAL_LIMIT_EXP           # the limit's exponent field
    for i in range(3):
        u, _, _ = _mul(e, p, rne, widt, err[i])
        integral[i], _, _ = _add(e, p, rne, integral[i], u)
        if (integral[i] >> (p - 1)) & ((1 << e) - 1) >= limit:
            integral[i] = (integral[i] & neg) | (np.int64(limit) << (p - 1))
        v, _, _ = _mul(e, p, rne, wp, err[i])
        q, _, _ = _add(e, p, rne, v, integral[i])
        q, _, _ = _mul(e, p, rne, q, sixteen)
        qfix[i], _ = _to_fixed(e, p, rne, a_width, a_frac, q)
    return w


#: The constant words of :func:`sim.attitude.aiding_constants` in :func:`_aid`'s order.
_AID_CONSTANTS = ("scale", "gate", "kp", "ki", "innovation", "floor", "span", "one", "sixteen")


@njit(cache=True)
def _run_aided(e, p, rne, rate_frac, dt_frac, a_width, a_frac, shift, corrected, dt, accel,
               every, c0, one, half, three, consts, angles, weights):
    c = c0.copy()
    qfix = np.zeros(3, np.int64)
    integral = np.zeros(3, np.int64)
    row = np.empty((1, 3), np.int64)
    step_dt = np.empty(1, np.int64)
    mats = np.empty((1, 9), np.int64)
    ang = np.empty((1, 3), np.int64)
    ov, sat = np.empty(1, np.bool_), np.empty(1, np.bool_)
    filtered = np.zeros(3, np.int64)
    for k in range(len(dt)):
        for i in range(3):
            row[0, i] = corrected[k, i] + (qfix[i] << shift)
            filtered[i] += ((accel[k, i] << ACCEL_FILTER_SHIFT) - filtered[i]) \
                >> ACCEL_FILTER_SHIFT
        step_dt[0] = dt[k]
        due = 1 if every and (k + 1) % every == 0 else 0
        _run(e, p, rne, rate_frac, dt_frac, a_width, a_frac, row, step_dt, due, c, one, half,
             three, mats, ang, ov, sat)
        c[:] = mats[0]
        angles[k] = ang[0]
        dtf, _, _ = _from_fixed(e, p, rne, dt_frac, dt[k])
        weights[k] = _aid(e, p, rne, a_width, a_frac, c, filtered, dtf, integral, consts[0],
                          consts[1], consts[2], consts[3], consts[4], consts[5], consts[6],
                          consts[7], consts[8], qfix)


def run_aided(fmt, rate_fixed, dt_fixed, angle, corrected, dt, accel, *,
              gains=DEFAULT_AIDING_GAINS, accel_gain_scale=DEFAULT_ACCEL_GAIN_SCALE,
              renormalize_every=0):
    """:func:`sim.attitude.propagate_aided`, one run, compiled: from corrected rates
    ``(n, 3)``, dt ``(n,)`` and accelerometer counts ``(n, 3)``, the angles ``(n, 3)`` in
    ``angle`` and the gate's weights ``(n,)`` (floats)."""
    corrected = np.ascontiguousarray(np.asarray(corrected, np.int64))
    dt = np.ascontiguousarray(np.asarray(dt, np.int64))
    accel = np.ascontiguousarray(np.asarray(accel, np.int64))
    if (corrected.shape != accel.shape or corrected.ndim != 2 or corrected.shape[1] != 3
            or dt.shape != corrected.shape[:1]):
        raise ValueError(f"corrected and accel must have shape (n, 3) and dt (n,), not "
                         f"{corrected.shape}, {accel.shape} and {dt.shape}")
    k = attitude.aiding_constants(fmt, gains, accel_gain_scale)
    consts = np.array([k[n] for n in _AID_CONSTANTS], np.int64)
    n = len(dt)
    angles, weights = np.empty((n, 3), np.int64), np.empty(n, np.int64)
    one, half, three = (int(fpmodel.encode(fmt, v)) for v in (1.0, 0.5, 3.0))
    _run_aided(*_spec(fmt), rate_fixed.frac_bits, dt_fixed.frac_bits, angle.width,
               angle.frac_bits, correction_shift(rate_fixed, angle), corrected, dt, accel,
               renormalize_every, _words(fmt, fpmodel.encode(fmt, np.eye(3).ravel())), one,
               half, three, consts, angles, weights)
    return angles, fpmodel.decode(fmt, weights.astype(np.uint64))


class AidedCoreStepper(CoreStepper):
    """:class:`CoreStepper` with the accelerometer aiding of
    :func:`sim.attitude.propagate_aided`: ``step(corrected, dt, accel)`` adds the correction
    in fixed point, updates, and forms the next correction from the update's accelerometer
    counts; ``weight`` is the last update's gate weight (a float), ``correction`` the fixed-
    point correction and ``integral`` the integral's words."""

    def __init__(self, fmt, rate_fixed, dt_fixed, angle, *, renormalize_every=0,
                 gains=DEFAULT_AIDING_GAINS, accel_gain_scale=DEFAULT_ACCEL_GAIN_SCALE):
        super().__init__(fmt, rate_fixed, dt_fixed, angle, renormalize_every=renormalize_every)
        k = attitude.aiding_constants(fmt, gains, accel_gain_scale)
        self._fmt = fmt
        self._aid_consts = tuple(k[n] for n in _AID_CONSTANTS)
        self._shift = correction_shift(rate_fixed, angle)
        self._angle_fmt = (angle.width, angle.frac_bits)
        self._qfix = np.zeros(3, np.int64)
        self._integral = np.zeros(3, np.int64)
        self._raw = np.zeros(3, np.int64)             # the filtered accelerometer words
        self.weight = 1.0

    @property
    def correction(self):
        return tuple(self._qfix.tolist())

    @property
    def integral(self):
        return self._integral.astype(np.uint64)

    def step(self, corrected, dt, accel):
        if not all(-32768 <= a <= 32767 for a in accel):
            raise ValueError(f"accel must be 16-bit counts, not {tuple(accel)!r}")
        rates = [int(r) + (int(q) << self._shift) for r, q in zip(corrected, self._qfix)]
        out = super().step(rates, dt)
        self._raw[:] = [accel_filter(int(s), int(a)) for s, a in zip(self._raw, accel)]
        dtf, _, _ = _from_fixed(*self._spec, self._formats[1].frac_bits, np.int64(dt))
        w = _aid(*self._spec, *self._angle_fmt, self._c, self._raw, dtf, self._integral,
                 *self._aid_consts, self._qfix)
        self.weight = float(fpmodel.decode(self._fmt, np.uint64(w)))
        return out


@njit(cache=True)
def _rounded(total, shift):
    # Rounded half up: an arithmetic shift floors negative values too.
    return (total + (np.int64(1) << (shift - 1))) >> shift if shift else total


@njit(cache=True)
def _sat(x, limit):
    if x > limit:
        return limit, True
    if x < -limit - 1:
        return -limit - 1, True
    return x, False


@njit(cache=True)
def _control(g, state, roll, pitch, p, q, r, w_roll, w_pitch, w_throttle, w_yaw, clear,
             motors):
    limit, centre, half, low, span = g[19], g[15], g[16], g[17], g[18]
    if clear:
        state[:] = 0
    commands = np.empty(3, np.int64)
    for i, (w, coef, shift) in enumerate(((w_roll, g[10], g[11]), (w_pitch, g[10], g[11]),
                                          (w_yaw, g[12], g[13]))):
        deflection = min(max(w, centre - half), centre + half) - centre
        commands[i], _ = _sat(_rounded(coef * deflection, shift), limit)
    throttle = min(max(w_throttle, low), low + span) - low
    saturated = False
    u = np.empty(2, np.int64)
    for axis in range(2):
        angle, rate = (roll, p) if axis == 0 else (pitch, q)
        e, v, e_prev = commands[axis] - angle, state[axis], state[2 + axis]
        v, s1 = _sat(_rounded(g[0] * v - g[1] * v + g[2] * (e - e_prev) + g[3] * e_prev,
                              g[4]), limit)
        out, s2 = _sat(_rounded(g[5] * v - g[6] * rate, g[7]), limit)
        state[axis], state[2 + axis] = v, e
        u[axis] = out
        saturated |= s1 | s2
    u_yaw, s3 = _sat(_rounded(g[8] * (commands[2] - r), g[9]), limit)
    saturated |= s3
    scale = np.int64(1) << g[14]
    mix = ((u[1], u_yaw), (-u[0], -u_yaw), (-u[1], u_yaw), (u[0], -u_yaw))
    for k in range(4):
        m = _rounded(throttle * scale + mix[k][0] + mix[k][1], g[14])
        clamped = min(max(m, 0), span)
        saturated |= clamped != m
        motors[k] = clamped
    return saturated


class ControlStepper:
    """:class:`sim.control.ControlModel` compiled, for the closed loop: ``step`` takes the
    same raw integers and returns ``(motors, saturated)``. tests/test_fastcore.py checks it
    against the model."""

    def __init__(self, model):
        from sim.control import _Sum
        coefficients = []
        for terms in (model._lead, model._rate, model._yaw, model._angle_stick,
                      model._yaw_stick):
            assert isinstance(terms, _Sum)
            coefficients += [*terms.coefficients, terms.shift]
        m = model.sticks
        self._g = np.array(coefficients + [model.frac_bits, m.centre, m.half, m.low,
                                           model.span, model.limit], np.int64)
        self._state = np.zeros(4, np.int64)
        self._motors = np.empty(4, np.int64)

    def step(self, roll, pitch, p, q, r, sticks, clear):
        saturated = _control(self._g, self._state, roll, pitch, p, q, r, *sticks, clear,
                             self._motors)
        return [int(m) for m in self._motors], bool(saturated)
