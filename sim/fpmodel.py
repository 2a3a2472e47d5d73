"""Bit-accurate, vectorised model of the custom float format (the golden model of the HDL).

Every function takes and returns numpy arrays of words (``uint64``) or fixed-point integers
(``int64``) and implements the semantics documented in :mod:`hdl.formats`. The method is the
textbook one written for numpy, not a transcription of the gateware: a sum is formed exactly
over a window of ``man_bits + 3`` extra places (beyond it the smaller operand only decides the
direction of rounding, kept as a sticky bit), a product exactly in 64 bits, and one routine,
:func:`_round_pack`, rounds any exact value to the format. The model is checked against exact
rational arithmetic for every format and against IEEE binary32 for ``FloatFormat(8, 24)``.

With ``flags=True`` the arithmetic functions also return the status flags the gateware raises:
``overflow`` (the rounded result was saturated) and ``underflow`` (a non-zero exact result was
flushed to zero). :func:`to_fixed` returns ``saturated`` in the same way.
"""

import numpy as np

from hdl.formats import check_float_format, check_fixed_format


__all__ = ["encode", "decode", "add", "sub", "mul", "from_fixed", "to_fixed"]


def _bit_length(x):
    """Bit length of each element of a non-negative int64 array (below 2**62)."""
    # frexp of the nearest float64 is exact, or one too large when rounding reached the next
    # power of two; the comparison corrects that case.
    n = np.frexp(x.astype(np.float64))[1].astype(np.int64)
    return n - ((x > 0) & (x < (np.int64(1) << np.maximum(n - 1, 0))))


def _unpack(fmt, words):
    w = np.asarray(words, dtype=np.uint64)
    if np.any(w >> np.uint64(fmt.width)):
        bad = w[(w >> np.uint64(fmt.width)) != 0].flat[0]
        raise ValueError(f"words must fit in {fmt.width} bits for {fmt.describe()}, "
                         f"not {int(bad):#x}")
    w = w.astype(np.int64)
    sign = (w >> (fmt.width - 1)) & 1
    exp = (w >> fmt.frac_bits) & fmt.max_exp
    frac = w & ((1 << fmt.frac_bits) - 1)
    mant = np.where(exp == 0, 0, frac | (1 << fmt.frac_bits))
    return sign, exp, mant


def _pack(fmt, sign, exp, frac):
    w = (sign << (fmt.width - 1)) | (exp << fmt.frac_bits) | frac
    return w.astype(np.uint64)


def _round_pack(fmt, sign, mant, scale, sticky, zero_sign):
    """Round ``(-1)**sign * (mant + d) * 2**scale`` to ``fmt``, ``0 <= d < 1``, ``d > 0`` iff
    ``sticky``.

    ``mant`` (int64, >= 0) must carry at least ``man_bits + 2`` significant bits wherever
    ``sticky`` is set, so that the sticky bit lies below the rounding position. A value that
    is exactly zero gets the sign ``zero_sign``. Returns ``(words, overflow, underflow)``.
    """
    p = fmt.man_bits
    mant = np.asarray(mant, np.int64)
    sticky = np.asarray(sticky, bool)
    n = _bit_length(mant)
    shift = n - p                                         # bits dropped by rounding
    right = np.maximum(shift, 0)
    q = np.where(shift >= 0, mant >> right, mant << np.maximum(-shift, 0))
    dropped = mant & ((np.int64(1) << right) - 1)
    half = np.where(right > 0, np.int64(1) << np.maximum(right - 1, 0), 0)
    if fmt.rounding == "nearest_even":
        above = (dropped > half) | ((dropped == half) & sticky & (right > 0))
        tie = (dropped == half) & ~sticky & (right > 0)
        q = q + (above | (tie & ((q & 1) == 1)))
    carry = q >> p                                        # rounding carried into a new bit
    q = q >> carry
    # The value is q * 2**(scale + shift + carry) with q of man_bits bits: 1.f * 2**(exp - bias).
    exp = scale + shift + carry + (p - 1) + fmt.bias
    is_zero = (mant == 0) & ~sticky
    overflow = ~is_zero & (exp > fmt.max_exp)
    underflow = ~is_zero & (exp < 1)
    frac = np.where(overflow, (1 << fmt.frac_bits) - 1, q & ((1 << fmt.frac_bits) - 1))
    exp = np.where(overflow, fmt.max_exp, exp)
    flushed = is_zero | underflow
    frac = np.where(flushed, 0, frac)
    exp = np.where(flushed, 0, exp)
    sign = np.where(is_zero, zero_sign, sign)
    return _pack(fmt, sign.astype(np.int64), exp.astype(np.int64), frac), overflow, underflow


def _result(words, overflow, underflow, flags):
    return (words, overflow, underflow) if flags else words


def encode(fmt, x, *, flags=False):
    """Round float64 values ``x`` to words of ``fmt`` (saturating, flushing, keeping -0.0).

    Raises
    ------
    ValueError
        If ``x`` holds a NaN or an infinity, which the format cannot represent.
    """
    check_float_format(fmt)
    x = np.asarray(x, np.float64)
    if not np.all(np.isfinite(x)):
        bad = x[~np.isfinite(x)].flat[0]
        raise ValueError(f"x must be finite to encode in {fmt.describe()}, not {bad}")
    sign = np.signbit(x).astype(np.int64)
    m, e = np.frexp(np.abs(x))                             # |x| = m * 2**e, 0.5 <= m < 1
    mant = np.ldexp(m, 53).astype(np.int64)                # exact: float64 has 53 bits
    return _result(*_round_pack(fmt, sign, mant, e.astype(np.int64) - 53, False, sign), flags)


def decode(fmt, words):
    """Exact float64 values of ``words``."""
    check_float_format(fmt)
    sign, exp, mant = _unpack(fmt, words)
    mag = np.ldexp(mant.astype(np.float64), (exp - fmt.bias - fmt.frac_bits).astype(np.int32))
    return np.where(sign == 1, -mag, mag)


def add(fmt, a, b, *, flags=False):
    """Rounded sums ``a + b`` of words."""
    check_float_format(fmt)
    sa, ea, ma = _unpack(fmt, a)
    sb, eb, mb = _unpack(fmt, b)
    sa, ea, ma, sb, eb, mb = np.broadcast_arrays(sa, ea, ma, sb, eb, mb)
    # Order by magnitude: |x| >= |y|. Zeros have mantissa 0 and exponent 0, so they sort low.
    a_big = (ea > eb) | ((ea == eb) & (ma >= mb))
    sx, ex, mx = (np.where(a_big, u, v) for u, v in ((sa, sb), (ea, eb), (ma, mb)))
    sy, ey, my = (np.where(a_big, v, u) for u, v in ((sa, sb), (ea, eb), (ma, mb)))
    # Exact over a window of L extra places; further out y is only a sticky bit, because then
    # |x + y| keeps at least 2 * man_bits + 2 significant bits and y lies below them all.
    L = fmt.man_bits + 3
    d = np.where(my == 0, 0, ex - ey)
    near = d <= L
    y_near = my << np.where(near, L - d, 0)
    far = np.maximum(d - L, 0)
    y_far = my >> np.minimum(far, 62)
    sticky = ~near & ((my & ((np.int64(1) << np.minimum(far, 62)) - 1)) != 0)
    y = np.where(near, y_near, y_far)
    x = mx << L
    subtract = sx != sy
    # x - (y + frac) with 0 < frac < 1 lies in (x - y - 1, x - y): borrow one and keep sticky.
    mant = np.where(subtract, x - y - sticky, x + y)
    scale = ex - fmt.bias - fmt.frac_bits - L
    words, ov, uf = _round_pack(fmt, sx, mant, scale, sticky, sa & sb)
    return _result(words, ov, uf, flags)


def sub(fmt, a, b, *, flags=False):
    """Rounded differences ``a - b`` of words (addition of ``b`` with its sign flipped)."""
    check_float_format(fmt)
    b = np.asarray(b, np.uint64) ^ np.uint64(1 << (fmt.width - 1))
    return add(fmt, a, b, flags=flags)


def mul(fmt, a, b, *, flags=False):
    """Rounded products ``a * b`` of words."""
    check_float_format(fmt)
    sa, ea, ma = _unpack(fmt, a)
    sb, eb, mb = _unpack(fmt, b)
    sign = sa ^ sb
    mant = ma * mb                                        # exact: at most 2 * 28 bits
    scale = ea + eb - 2 * (fmt.bias + fmt.frac_bits)
    words, ov, uf = _round_pack(fmt, sign, mant, scale, False, sign)
    return _result(words, ov, uf, flags)


def from_fixed(fmt, fixed, ints, *, flags=False):
    """Round signed fixed-point words ``ints`` of format ``fixed`` to float words of ``fmt``."""
    check_float_format(fmt)
    check_fixed_format(fixed)
    v = np.asarray(ints, np.int64)
    if np.any((v < fixed.min_int) | (v > fixed.max_int)):
        bad = v[(v < fixed.min_int) | (v > fixed.max_int)].flat[0]
        raise ValueError(f"ints must fit {fixed.describe()}, not {int(bad)}")
    sign = (v < 0).astype(np.int64)
    words, ov, uf = _round_pack(fmt, sign, np.abs(v), -fixed.frac_bits, False, 0)
    return _result(words, ov, uf, flags)


def to_fixed(fmt, fixed, words, *, flags=False):
    """Round float words to signed fixed point ``fixed`` with ``fmt.rounding``, saturating.

    With ``flags=True`` returns ``(ints, saturated)``.
    """
    check_float_format(fmt)
    check_fixed_format(fixed)
    sign, exp, mant = _unpack(fmt, words)
    shift = exp - fmt.bias - fmt.frac_bits + fixed.frac_bits   # value * 2**frac = mant * 2**shift
    # Left shifts that would leave the fixed range saturate; clamp them before shifting.
    too_big = (mant != 0) & (_bit_length(mant) + shift > fixed.width)
    left = np.clip(shift, 0, 62 - fmt.man_bits)
    # Right shifts beyond 62 drop all of a mantissa of at most 28 bits, as 62 does: clamp.
    right = np.clip(-shift, 0, 62)
    q = np.where(shift >= 0, mant << left, mant >> right)
    if fmt.rounding == "nearest_even":
        dropped = np.where(shift < 0, mant & ((np.int64(1) << right) - 1), 0)
        half = np.where(shift < 0, np.int64(1) << np.maximum(right - 1, 0), 0)
        up = (shift < 0) & ((dropped > half) | ((dropped == half) & ((q & 1) == 1)))
        q = q + up
    limit = np.where(sign == 1, -fixed.min_int, fixed.max_int)
    saturated = too_big | (q > limit)
    q = np.where(saturated, limit, q)
    ints = np.where(sign == 1, -q, q).astype(np.int64)
    return (ints, saturated) if flags else ints
