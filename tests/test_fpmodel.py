"""The bit-accurate float model against exact rationals and against IEEE binary32."""

import numpy as np
import pytest

import exact
from hdl.formats import FloatFormat, FixedFormat
from sim import fpmodel
from vectors import corner_pairs, random_pairs, word


FORMATS = [
    FloatFormat(6, 18), FloatFormat(8, 24), FloatFormat(4, 8), FloatFormat(6, 18, "truncate"),
    FloatFormat(2, 2), FloatFormat(3, 5, "truncate"), FloatFormat(5, 11), FloatFormat(10, 28),
]
IDS = [f.describe() for f in FORMATS]


def _operands(fmt, n, seed):
    rng = np.random.default_rng(seed)
    a, b = random_pairs(fmt, n, rng)
    corners = corner_pairs(fmt)
    a = np.concatenate([a, np.array([c[1] for c in corners], np.uint64)])
    b = np.concatenate([b, np.array([c[2] for c in corners], np.uint64)])
    return a, b


def _check(model_out, reference, a, b, what):
    words, ov, uf = model_out
    for k in range(len(a)):
        got = (int(words[k]), bool(ov[k]), bool(uf[k]))
        want = reference(int(a[k]), int(b[k]))
        assert got == want, f"{what}({int(a[k]):#x}, {int(b[k]):#x}): {got} != {want}"


@pytest.mark.parametrize("fmt", FORMATS, ids=IDS)
def test_add_sub_mul_exact(fmt):
    a, b = _operands(fmt, 10_000, seed=fmt.width)
    _check(fpmodel.add(fmt, a, b, flags=True), lambda x, y: exact.add(fmt, x, y), a, b, "add")
    _check(fpmodel.sub(fmt, a, b, flags=True),
           lambda x, y: exact.add(fmt, x, y ^ (1 << (fmt.width - 1))), a, b, "sub")
    _check(fpmodel.mul(fmt, a, b, flags=True), lambda x, y: exact.mul(fmt, x, y), a, b, "mul")


def test_corner_flags_seen():
    # The corner table must really reach saturation, flushing and ties, or it tests little.
    fmt = FloatFormat(6, 18)
    a, b = _operands(fmt, 0, seed=0)
    _, ov, uf = fpmodel.mul(fmt, a, b, flags=True)
    _, aov, auf = fpmodel.add(fmt, a, b, flags=True)
    assert ov.any() and uf.any() and aov.any() and auf.any()


def test_signed_zeros():
    fmt = FloatFormat()
    pz, nz = word(fmt, 0, 0), word(fmt, 1, 0)
    one = word(fmt, 0, fmt.bias)
    assert fpmodel.add(fmt, [pz, nz, pz, nz, one], [pz, nz, nz, pz, one | 1 << 23]).tolist() \
        == [pz, nz, pz, pz, pz]
    assert fpmodel.mul(fmt, [nz, one | 1 << 23], [one, pz]).tolist() == [nz, nz]


def _float32_operands(rng, n, spread):
    x = rng.standard_normal(n) * np.exp2(rng.integers(-spread, spread, n))
    return x.astype(np.float32)


def test_binary32_matches_ieee():
    # FloatFormat(8, 24) is IEEE binary32 wherever operands and results are normal numbers.
    fmt = FloatFormat(8, 24)
    rng = np.random.default_rng(32)
    n = 400_000
    x = _float32_operands(rng, n, 40)
    y = _float32_operands(rng, n, 40)
    y[: n // 4] = -x[: n // 4] * np.float32(1 + 2.0 ** -20)   # heavy cancellation
    a, b = x.view(np.uint32).astype(np.uint64), y.view(np.uint32).astype(np.uint64)
    tiny = np.finfo(np.float32).tiny
    for op, ieee in ((fpmodel.add, x + y), (fpmodel.sub, x - y), (fpmodel.mul, x * y)):
        normal = (np.abs(ieee) >= tiny) & np.isfinite(ieee)
        got = op(fmt, a, b)[normal]
        want = ieee[normal].view(np.uint32).astype(np.uint64)
        assert normal.mean() > 0.99
        mismatch = np.flatnonzero(got != want)
        assert mismatch.size == 0, (f"{op.__name__}: {mismatch.size} mismatches, first "
                                    f"{x[normal][mismatch[0]]!r}, {y[normal][mismatch[0]]!r}")


def test_encode_decode():
    fmt = FloatFormat(8, 24)
    x = np.array([0.0, -0.0, 1.0, -2.5, 3.1415926, 1e-30, 6.0e37], np.float64)
    words = fpmodel.encode(fmt, x)
    assert words.tolist() == x.astype(np.float32).view(np.uint32).tolist()
    assert np.array_equal(fpmodel.decode(fmt, words), x.astype(np.float32).astype(np.float64))
    assert np.signbit(fpmodel.decode(fmt, words))[1]
    small = FloatFormat(4, 8)
    w, ov, uf = fpmodel.encode(small, [1e6, -1e6, 1e-6, -1e-6], flags=True)
    assert ov.tolist() == [True, True, False, False]
    assert uf.tolist() == [False, False, True, True]
    assert fpmodel.decode(small, w).tolist() == [small.max_value, -small.max_value, 0.0, -0.0]


def test_encode_matches_exact():
    rng = np.random.default_rng(5)
    for fmt in FORMATS:
        x = rng.standard_normal(500) * np.exp2(rng.integers(-fmt.bias - 3, fmt.bias + 3, 500))
        for xi, w in zip(x, fpmodel.encode(fmt, x)):
            from fractions import Fraction
            assert int(w) == exact.round_exact(fmt, Fraction(float(xi)))[0], (fmt, xi)


FIXED = [FixedFormat(16, 0), FixedFormat(2, 14), FixedFormat(4, 40), FixedFormat(1, 7),
         FixedFormat(24, 8)]


@pytest.mark.parametrize("fmt", FORMATS[:4], ids=IDS[:4])
@pytest.mark.parametrize("fixed", FIXED, ids=[f.describe() for f in FIXED])
def test_fixed_conversions_exact(fmt, fixed):
    rng = np.random.default_rng(fixed.width + fmt.width)
    ints = rng.integers(fixed.min_int, fixed.max_int, 1500, endpoint=True)
    ints = np.concatenate([ints, [0, 1, -1, fixed.min_int, fixed.max_int, fixed.min_int + 1]])
    got = fpmodel.from_fixed(fmt, fixed, ints, flags=True)
    for k, n in enumerate(ints):
        want = exact.from_fixed(fmt, fixed, int(n))
        assert (int(got[0][k]), bool(got[1][k]), bool(got[2][k])) == want, (fixed, int(n))
    words = rng.integers(0, 1 << fmt.width, 1500, dtype=np.uint64)
    values, saturated = fpmodel.to_fixed(fmt, fixed, words, flags=True)
    for k, w in enumerate(words):
        assert (int(values[k]), bool(saturated[k])) == exact.to_fixed(fmt, fixed, int(w)), \
            (fixed, hex(int(w)))


def test_round_trip_fixed_float_fixed_is_exact_when_wide_enough():
    # Every Q16.0 integer is exact in an 18-bit mantissa, so the round trip is the identity.
    fmt, fixed = FloatFormat(6, 18), FixedFormat(16, 0)
    ints = np.arange(fixed.min_int, fixed.max_int + 1)
    back = fpmodel.to_fixed(fmt, fixed, fpmodel.from_fixed(fmt, fixed, ints))
    assert np.array_equal(back, ints)


def test_errors():
    fmt = FloatFormat()
    with pytest.raises(ValueError, match=r"^x must be finite to encode in float\(e6, m18, "
                                         r"nearest_even\), not nan$"):
        fpmodel.encode(fmt, [1.0, float("nan")])
    with pytest.raises(ValueError, match=r"^words must fit in 24 bits for .*, not 0x1000000$"):
        fpmodel.decode(fmt, [1 << 24])
    with pytest.raises(TypeError, match=r"^fmt must be a FloatFormat, not 3$"):
        fpmodel.add(3, 0, 0)
    with pytest.raises(ValueError, match=r"^ints must fit Q2\.14, not 32768$"):
        fpmodel.from_fixed(fmt, FixedFormat(2, 14), [32768])
    with pytest.raises(TypeError, match=r"^fixed must be a FixedFormat, not 'Q2.14'$"):
        fpmodel.to_fixed(fmt, "Q2.14", [0])
