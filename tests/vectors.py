"""Test vectors for the float units: a corner-case table and random operands, for any format.

The corner table is built from the format's parameters (not from any implementation), so that
the same cases exercise every format: zeros of both signs, x + (-x), exponent differences of
0, 1, man_bits and beyond, cancellation to a single bit, rounding ties both ways, a carry out
on rounding, overflow to saturation and underflow to zero. The rounding pairs are built to
drop chosen bits on each normalisation path of the multiplier and the adder, and
:func:`rounding_class` tells from the exact result how each rounds.
"""

from fractions import Fraction

import numpy as np

from exact import value
from sim.gx1 import Packet


def word(fmt, sign, exp, frac=0):
    """Pack a word from its fields; ``exp`` is clamped into the format's range by the caller."""
    assert 0 <= exp <= fmt.max_exp and 0 <= frac < (1 << fmt.frac_bits), (exp, frac)
    return (sign << (fmt.width - 1)) | (exp << fmt.frac_bits) | frac


def neg(fmt, w):
    return w ^ (1 << (fmt.width - 1))


def corner_pairs(fmt):
    """``(name, a, b)`` operand pairs for the adder and the multiplier."""
    p, f = fmt.man_bits, fmt.frac_bits
    ones = (1 << f) - 1
    mid = (fmt.max_exp + 1) // 2                       # an exponent with room on both sides
    one = word(fmt, 0, mid)                            # 2**(mid - bias), called "1" below
    ulp1 = word(fmt, 0, mid, 1)                        # 1 + ulp
    pz, nz = word(fmt, 0, 0), word(fmt, 1, 0)
    junk_zero = word(fmt, 0, 0, ones)                  # exp 0: a zero whatever the fraction
    mx = word(fmt, 0, fmt.max_exp, ones)
    mn = word(fmt, 0, 1)
    cases = [
        ("+0 + +0", pz, pz), ("+0 + -0", pz, nz), ("-0 + +0", nz, pz), ("-0 + -0", nz, nz),
        ("x + +0", ulp1, pz), ("-0 + x", nz, neg(fmt, ulp1)), ("junk zero + x", junk_zero, one),
        ("x + junk zero", neg(fmt, ulp1), junk_zero),
        ("x + -x", ulp1, neg(fmt, ulp1)), ("-x + x", neg(fmt, one), one),
        ("x + x", ulp1, ulp1), ("equal exp", word(fmt, 0, mid, ones), word(fmt, 0, mid, 1)),
        ("equal exp sub", word(fmt, 0, mid, ones), word(fmt, 1, mid, 1)),
        ("cancel to one bit", ulp1, neg(fmt, one)),
        ("cancel to one bit, lower exp", one, word(fmt, 1, mid - 1, ones)),
        ("max + max", mx, mx), ("-max - max", neg(fmt, mx), neg(fmt, mx)),
        ("max * max", mx, mx), ("min + min", mn, mn), ("min - min", mn, neg(fmt, mn)),
        ("(min+ulp) - min", word(fmt, 0, 1, 1), neg(fmt, mn)),
        ("-(min+ulp) + min", word(fmt, 1, 1, 1), mn),
        ("min * min", mn, mn), ("-min * min", neg(fmt, mn), mn),
        ("min * half", mn, word(fmt, 0, max(fmt.bias - 1, 1))),
        ("one * x", word(fmt, 0, fmt.bias), word(fmt, 0, mid, ones)),
        ("-one * x", word(fmt, 1, fmt.bias), word(fmt, 0, mid, ones)),
        ("ones * ones", word(fmt, 0, mid, ones), word(fmt, 0, mid, ones)),
        ("max * min", mx, mn), ("x * -0", ulp1, nz), ("-x * +0", neg(fmt, ulp1), pz),
    ]
    for d in sorted({0, 1, 2, p - 1, p, p + 1, p + 2, p + 3, p + 4, 2 * p + 3, fmt.max_exp - 1}):
        if mid - d >= 1:                               # exponent difference d below "1"
            for sb in (0, 1):
                for frac in (0, 1, ones):
                    cases.append((f"d={d} s={sb} f={frac}", word(fmt, 0, mid, ones if frac else 0),
                                  word(fmt, sb, mid - d, frac)))
        if fmt.max_exp - d >= 1:                       # from the top of the range downward
            cases.append((f"top d={d}", word(fmt, 0, fmt.max_exp, 1),
                          word(fmt, 1, fmt.max_exp - d, ones)))
    # Ties: x + half an ulp of x is exactly halfway. Even x rounds down, odd x rounds up.
    if mid - p >= 1:
        half = word(fmt, 0, mid - p)
        cases += [("tie to even, down", one, half), ("tie to even, up", ulp1, half),
                  ("tie, negative", neg(fmt, ulp1), neg(fmt, half)),
                  ("tie, carry out", word(fmt, 0, mid, ones), half),
                  ("just above tie", one, word(fmt, 0, mid - p, 1)),
                  ("sub tie", word(fmt, 0, mid, 2), neg(fmt, half)),
                  ("carry out to overflow", mx, word(fmt, 0, fmt.max_exp - p))]
    # Multiplier ties: (1 + 2**-k)(1 + 2**-k) has a bit just below the last place for p = 2k.
    k = p // 2
    if k >= 1 and k <= f:
        t = word(fmt, 0, mid, 1 << (f - k))
        cases.append(("mul near tie", t, t))
    return cases


def random_pairs(fmt, n, rng):
    """``n`` random operand pairs: half uniform words, half with nearby exponents (more
    alignment, cancellation and rounding work than uniform words give)."""
    a = rng.integers(0, 1 << fmt.width, n, dtype=np.uint64)
    b = rng.integers(0, 1 << fmt.width, n, dtype=np.uint64)
    near = rng.random(n) < 0.5
    flip = rng.integers(0, 1 << min(fmt.frac_bits + 3, fmt.width - 1), n).astype(np.uint64)
    b = np.where(near, a ^ flip, b)
    return a, b


def pack_operands(fmt, a, b, sub):
    """Packed :func:`hdl.fpmath.operands_layout` payloads."""
    w = fmt.width
    return [int(x) | int(y) << w | int(s) << 2 * w for x, y, s in zip(a, b, sub)]


def pack_results(fmt, words, ov, uf):
    """Packed :func:`hdl.fpmath.result_layout` payloads."""
    w = fmt.width
    return [int(x) | int(o) << w | int(u) << (w + 1) for x, o, u in zip(words, ov, uf)]


def model_add(fmt, a, b, sub):
    """The model's ``a + b``, or ``a - b`` where ``sub``, with flags."""
    from sim import fpmodel
    plus = fpmodel.add(fmt, a, b, flags=True)
    minus = fpmodel.sub(fmt, a, b, flags=True)
    return [np.where(sub == 1, m, p) for p, m in zip(plus, minus)]


def random_packet(rng, header=0x03):
    """A GX1 vector packet with uniformly random words (``rng``: a :class:`random.Random`)."""
    words = [rng.randrange(-32768, 32768) for _ in range(9)]
    return Packet(header, tuple(words[0:3]), tuple(words[3:6]), tuple(words[6:9]),
                  rng.randrange(65536))


def rounding_class(fmt, a, b, sub=0, mul=False):
    """How the exact result of ``a * b`` (``mul``) or ``a +- b`` is rounded, from exact
    rationals: ``(path, bits, odd)``. ``odd`` is the last kept place; ``bits`` names the
    dropped part ``r`` (in units of the result's last place, ``0 <= r < 1``): "exact",
    "low" (only below 1/8), "quarter" (1/4: the bit just below the rounding bit), "tie"
    (1/2), "tie+low" (1/2 and only below 1/8: the sticky bit alone), "tie+quarter" (3/4),
    or "other". ``path`` is the multiplier's normalisation ("top": the significands'
    product is 2 or more, else "low") or the adder's ("carry": the result's exponent above
    both operands', "same", "shift1" and "shift2": below the larger's by one or more)."""
    x = value(fmt, a) * value(fmt, b) if mul else \
        value(fmt, a) + (-1 if sub else 1) * value(fmt, b)
    mag = abs(x)
    if mag == 0:
        return None
    e = mag.numerator.bit_length() - mag.denominator.bit_length()
    if Fraction(2) ** e > mag:
        e -= 1
    scaled = mag / Fraction(2) ** (e - fmt.frac_bits)
    q, r = divmod(scaled, 1)
    low = 0 < r % Fraction(1, 8)
    bits = {Fraction(0): "exact", Fraction(1, 4): "quarter", Fraction(1, 2): "tie",
            Fraction(3, 4): "tie+quarter"}.get(r)
    if bits is None:
        bits = "low" if low and r < Fraction(1, 8) else \
            "tie+low" if low and Fraction(1, 2) < r < Fraction(5, 8) else "other"
    exps = [w >> fmt.frac_bits & fmt.max_exp for w in (a, b)]
    if mul:
        path = "top" if e > exps[0] + exps[1] - 2 * fmt.bias else "low"
    else:
        top = max(exps) - fmt.bias
        path = {1: "carry", 0: "same", -1: "shift1"}.get(e - top, "shift2")
    return path, bits, int(q) & 1


def mul_rounding_pairs(fmt, rng):
    """Operand pairs for the multiplier, built so that the significands' product (``2p``
    bits, p = man_bits) drops exactly the chosen bits on each normalisation path: nothing,
    only the lowest sticky bit, only the bit below the rounding bit, an exact tie, a tie
    with either of those, each with an even and an odd last place, and a round up that
    carries out of the significand (only below 2: above, the product of two p-bit
    significands never reaches it). ``rng``: a :class:`random.Random`."""
    p, f = fmt.man_bits, fmt.frac_bits
    pairs = []
    for top in (True, False):
        k = p if top else p - 1                     # the dropped bits
        for dropped in (0, 1, 1 << (k - 2), 1 << (k - 1), (1 << (k - 1)) + 1,
                        (1 << (k - 1)) + (1 << (k - 2))):
            for odd in (0, 1):
                residue = (odd << k) | dropped        # the product's low k + 1 bits
                pairs.append(_mul_pair(fmt, rng, residue, k + 1, top))
    # Below 2: the kept bits all ones and rounding up (the dropped part at least a half).
    for _ in range(1000):
        a = rng.randrange(1 << (p - 1), 1 << p)
        b = ((1 << (2 * p - 1)) - 1) // a
        if b >= 1 << (p - 1) and a * b >= (1 << (2 * p - 1)) - (1 << (p - 2)):
            pairs.append((a, b))
            break
    else:
        raise AssertionError("no carry-out pair")
    # Significands to words: a in [1, 2), b at an exponent with room on both sides; signs
    # mixed.
    mid = (fmt.max_exp + 1) // 2
    return [(word(fmt, n & 1, fmt.bias, a - (1 << f)), word(fmt, n >> 1 & 1, mid, b - (1 << f)))
            for n, (a, b) in enumerate(pairs)]


def _mul_pair(fmt, rng, residue, bits, top):
    """Significands ``(a, b)`` of ``man_bits`` bits whose product is ``residue`` modulo
    ``2**bits`` and at least ``2**(2 man_bits - 1)`` iff ``top``."""
    p = fmt.man_bits
    v = bits if residue == 0 else (residue & -residue).bit_length() - 1
    i = v // 2                                      # a = 2**i * odd, b = 2**(v - i) * odd
    j = v - i
    modulus = bits - v
    for _ in range(10_000):
        a = rng.randrange(1 << (p - 1 - i), 1 << (p - i)) | 1
        b = (residue >> v) * pow(a, -1, 1 << modulus) % (1 << modulus) if modulus else 1
        low, high = 1 << (p - 1 - j), 1 << (p - j)  # the odd part of b, in range
        if modulus:
            step = 1 << modulus
            first = low + (b - low) % step
            if first >= high:
                continue
            b = rng.randrange(first, high, step) if high - first > step else first
        else:
            b = rng.randrange(low, high) | (1 if j < p - 1 else 0)
        sa, sb = a << i, b << j
        if (sa * sb >= 1 << (2 * p - 1)) == top:
            assert sa * sb % (1 << bits) == residue
            return sa, sb
    raise AssertionError(f"no pair for residue {residue:#x} mod 2**{bits}, top {top}")


def add_rounding_pairs(fmt):
    """Operand pairs and ``sub`` for the adder: significands whose sum or difference at
    exponent differences around the significand's width drops nothing, an exact tie, the
    bit below the rounding bit, or only the smaller operand's lowest bit, with and without
    a carry out or a one-place normalisation, even and odd last places."""
    p, f = fmt.man_bits, fmt.frac_bits
    ones = (1 << f) - 1
    top = fmt.max_exp - 1                           # room below for the largest difference
    xs = [0, 1, ones, ones - 1, 2]                  # fractions of the larger operand
    # The last two: 1.0 less them drops a tie with a low bit or three quarters, even.
    ys = [0, 1, 1 << (f - 1), (1 << (f - 1)) | 1, ones, (1 << (f - 1)) - 1,
          1 << (f - 2)]
    cases = []
    for d in sorted({0, 1, 2, 3, p - 3, p - 2, p - 1, p, p + 1, p + 2, p + 3, 2 * p + 3}):
        if d >= top:
            continue
        for x in xs:
            for y in ys:
                for sub in (0, 1):
                    cases.append((word(fmt, 0, top, x), word(fmt, 0, top - d, y), sub))
    return cases
