"""Test vectors for the float units: a corner-case table and random operands, for any format.

The corner table is built from the format's parameters (not from any implementation), so that
the same cases exercise every format: zeros of both signs, x + (-x), exponent differences of
0, 1, man_bits and beyond, cancellation to a single bit, rounding ties both ways, a carry out
on rounding, overflow to saturation and underflow to zero.
"""

import numpy as np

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
