"""Exact rational reference of the float format, one scalar at a time.

Independent of both the gateware and :mod:`sim.fpmodel`: values are
:class:`fractions.Fraction`, the rounding is done on integers by its definition (nearest
representable, ties to the even significand, or toward zero), and the format's range rules
are applied afterwards, as the contract in :mod:`hdl.formats` states.
"""

from fractions import Fraction


def value(fmt, word):
    """Exact value of a word (``-0`` is returned as ``0``; see :func:`sign`)."""
    sign = word >> (fmt.width - 1) & 1
    exp = word >> fmt.frac_bits & fmt.max_exp
    frac = word & ((1 << fmt.frac_bits) - 1)
    if exp == 0:
        return Fraction(0)
    significand = Fraction((1 << fmt.frac_bits) | frac, 1 << fmt.frac_bits)
    mag = significand * Fraction(2) ** (exp - fmt.bias)
    return -mag if sign else mag


def sign(fmt, word):
    return word >> (fmt.width - 1) & 1


def round_exact(fmt, x, zero_sign=0):
    """Word nearest to the rational ``x`` by ``fmt``'s rules, with ``(word, overflow,
    underflow)``. An exact zero gets ``zero_sign``."""
    if x == 0:
        return zero_sign << (fmt.width - 1), False, False
    s = 1 if x < 0 else 0
    mag = abs(x)
    # Find e with 2**e <= mag < 2**(e+1).
    e = mag.numerator.bit_length() - mag.denominator.bit_length()
    if Fraction(2) ** e > mag:
        e -= 1
    assert Fraction(2) ** e <= mag < Fraction(2) ** (e + 1)
    scaled = mag / Fraction(2) ** (e - fmt.frac_bits)      # in [2**frac_bits, 2**man_bits)
    q, rem = divmod(scaled.numerator, scaled.denominator)
    rem = Fraction(rem, scaled.denominator)
    if fmt.rounding == "nearest_even":
        if rem > Fraction(1, 2) or (rem == Fraction(1, 2) and q % 2 == 1):
            q += 1
    if q == 1 << fmt.man_bits:
        q >>= 1
        e += 1
    field = e + fmt.bias
    if field < 1:
        return s << (fmt.width - 1), False, True
    if field > fmt.max_exp:
        field, q = fmt.max_exp, (1 << fmt.man_bits) - 1     # saturate
        return (s << (fmt.width - 1)) | (field << fmt.frac_bits) | (q - (1 << fmt.frac_bits)), \
            True, False
    return (s << (fmt.width - 1)) | (field << fmt.frac_bits) | (q - (1 << fmt.frac_bits)), \
        False, False


def add(fmt, a, b):
    total = value(fmt, a) + value(fmt, b)
    return round_exact(fmt, total, zero_sign=sign(fmt, a) & sign(fmt, b))


def mul(fmt, a, b):
    s = sign(fmt, a) ^ sign(fmt, b)
    prod = value(fmt, a) * value(fmt, b)
    word, ov, uf = round_exact(fmt, prod, zero_sign=s)
    return word, ov, uf


def to_fixed(fmt, fixed, word):
    """Fixed-point integer nearest to a word by ``fmt.rounding``, saturating; with a flag."""
    scaled = value(fmt, word) * (1 << fixed.frac_bits)
    mag = abs(scaled)
    q, rem = divmod(mag.numerator, mag.denominator)
    rem = Fraction(rem, mag.denominator)
    if fmt.rounding == "nearest_even":
        if rem > Fraction(1, 2) or (rem == Fraction(1, 2) and q % 2 == 1):
            q += 1
    n = -q if scaled < 0 else q
    if n > fixed.max_int:
        return fixed.max_int, True
    if n < fixed.min_int:
        return fixed.min_int, True
    return n, False


def from_fixed(fmt, fixed, n):
    return round_exact(fmt, Fraction(n, 1 << fixed.frac_bits), zero_sign=0)
