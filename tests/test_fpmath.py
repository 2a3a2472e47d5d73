"""The float units in pysim against the bit-accurate model: corner table, random vectors,
latency, handshake, parameter errors (the bit-serial units' random vectors in Verilator, on their
emitted Verilog, their first ones in pysim too)."""

import random

import numpy as np
import pytest

from hdl.fpmath import (FloatFormat, FixedFormat, Latency, FloatMul, ParallelFloatAdd,
                        IterativeFloatAdd, ParallelFixedToFloat, IterativeFixedToFloat,
                        ParallelFloatToFixed, FLOAT_ADD, FIXED_TO_FLOAT, FLOAT_TO_FIXED)
from sim import fpmodel
from components import rejection, elaborated
from streams import run_stream, run_stream_verilated
from vectors import (corner_pairs, random_pairs, word, neg, pack_operands, pack_results,
                     model_add, rounding_class, mul_rounding_pairs, add_rounding_pairs)
import exact


FORMATS = [FloatFormat(6, 18), FloatFormat(8, 24), FloatFormat(4, 8),
           FloatFormat(6, 18, "truncate")]
IDS = [f.describe() for f in FORMATS]
N_RANDOM = 10_000


def _vectors(fmt, seed, n=N_RANDOM):
    rng = np.random.default_rng(seed)
    corners = corner_pairs(fmt)
    ca = np.array([c[1] for c in corners], np.uint64)
    cb = np.array([c[2] for c in corners], np.uint64)
    ra, rb = random_pairs(fmt, n, rng)
    # Every corner case both as an addition and as a subtraction.
    a = np.concatenate([ca, ca, ra])
    b = np.concatenate([cb, cb, rb])
    sub = np.concatenate([np.zeros(len(ca), int), np.ones(len(ca), int),
                          rng.integers(0, 2, n)])
    return a, b, sub


def _mismatches(got, want, a, b):
    bad = [k for k in range(len(want)) if got[k] != want[k]]
    return [(hex(int(a[k])), hex(int(b[k])), hex(got[k]), hex(want[k])) for k in bad[:5]], len(bad)


def _add_vectors(fmt, arch):
    return _vectors(fmt, seed=fmt.width + len(arch))


@pytest.mark.parametrize("fmt", FORMATS, ids=IDS)
def test_iterative_add_begins_as_in_pysim(fmt, verilator):
    """The first 300 operations of the iterative adder's run below in pysim and in
    Verilator: the same results after the same cycles."""
    a, b, sub = (v[:300] for v in _add_vectors(fmt, "iterative"))
    runs = [run(IterativeFloatAdd(fmt), pack_operands(fmt, a, b, sub))
            for run in (run_stream, run_stream_verilated)]
    assert runs[0] == runs[1]


@pytest.mark.parametrize("fmt", FORMATS, ids=IDS)
@pytest.mark.parametrize("arch", FLOAT_ADD)
def test_add_matches_model(fmt, arch, request):
    a, b, sub = _add_vectors(fmt, arch)
    dut = FLOAT_ADD[arch](fmt)
    if arch == "parallel":
        run = run_stream(dut, pack_operands(fmt, a, b, sub), vcd_name=f"add_{arch}_{fmt.width}")
    else:       # in Verilator (its first operations in pysim too, above)
        request.getfixturevalue("verilator")
        run = run_stream_verilated(dut, pack_operands(fmt, a, b, sub))
    want = pack_results(fmt, *model_add(fmt, a, b, sub))
    first, count = _mismatches(run.outputs, want, a, b)
    assert count == 0, f"{count} mismatches, first: {first}"
    if dut.latency.exact:       # compare, order, align, add, normalise, round
        assert set(run.latencies) == {dut.latency.cycles} == {6}
    else:
        assert fmt.man_bits + 6 <= min(run.latencies) <= max(run.latencies) <= dut.latency.cycles


@pytest.mark.parametrize("fmt", FORMATS, ids=IDS)
def test_mul_matches_model(fmt):
    a, b, sub = _vectors(fmt, seed=fmt.width + 100)
    dut = FloatMul(fmt)
    run = run_stream(dut, pack_operands(fmt, a, b, sub), vcd_name=f"mul_{fmt.width}")
    want = pack_results(fmt, *fpmodel.mul(fmt, a, b, flags=True))
    first, count = _mismatches(run.outputs, want, a, b)
    assert count == 0, f"{count} mismatches, first: {first}"
    # The operands, the product, the normalisation, the rounding; above 17 fraction bits
    # (binary32's 23) the partial products' sum besides.
    stages = 4 if fmt.frac_bits <= 17 else 5
    assert set(run.latencies) == {dut.latency.cycles} == {stages} and dut.latency.exact


# What is dropped below the last place, by exact rationals (vectors.rounding_class): nothing,
# only the lowest bits, the bit below the rounding bit, a tie, a tie with either of those.
DROPPED = ("exact", "low", "quarter", "tie", "tie+low", "tie+quarter")


def _exact_results(fmt, results):
    """Packed results of exact rational arithmetic (tests/exact.py), checked against the
    model the other tests compare with."""
    words, ov, uf = (np.array(v) for v in zip(*results))
    return pack_results(fmt, words, ov, uf)


@pytest.mark.parametrize("fmt", FORMATS, ids=IDS)
def test_mul_rounds_on_both_normalisation_paths(fmt):
    """Products built to drop each rounding pattern on both normalisation paths, with an even
    and an odd last place, in both operand orders, against exact rationals."""
    pairs = mul_rounding_pairs(fmt, random.Random(fmt.width))
    pairs += [(b, a) for a, b in pairs]
    classes = {rounding_class(fmt, a, b, mul=True) for a, b in pairs}
    assert {(p, d, o) for p in ("top", "low") for d in DROPPED for o in (0, 1)} <= classes
    a, b = (np.array(v, np.uint64) for v in zip(*pairs))
    want = _exact_results(fmt, [exact.mul(fmt, int(x), int(y)) for x, y in pairs])
    assert want == pack_results(fmt, *fpmodel.mul(fmt, a, b, flags=True))
    run = run_stream(FloatMul(fmt), pack_operands(fmt, a, b, np.zeros(len(a), int)))
    first, count = _mismatches(run.outputs, want, a, b)
    assert count == 0, f"{count} mismatches, first: {first}"


def _add_rounding_cases(fmt, per_class=3):
    """Up to ``per_class`` of the adder's built cases for each way they round."""
    cases, seen = [], {}
    for a, b, sub in add_rounding_pairs(fmt):
        c = rounding_class(fmt, a, b, sub)
        if seen.get(c, 0) < per_class:
            seen[c] = seen.get(c, 0) + 1
            cases.append((a, b, sub))
    return cases, set(seen)


@pytest.mark.parametrize("fmt", FORMATS, ids=IDS)
@pytest.mark.parametrize("arch", FLOAT_ADD)
def test_add_rounds_on_every_normalisation_path(fmt, arch, request):
    """Sums and differences built to drop each rounding pattern after a carry out, without a
    shift and after a shift by one, with an even and an odd last place, against exact
    rationals (the iterative adder in Verilator)."""
    cases, classes = _add_rounding_cases(fmt)
    assert {(p, d, o) for p in ("carry", "same", "shift1") for d in DROPPED
            for o in (0, 1)} | {("shift2", "exact", 0)} <= classes
    a, b, sub = (np.array(v) for v in zip(*cases))
    a, b = a.astype(np.uint64), b.astype(np.uint64)
    want = _exact_results(fmt, [exact.add(fmt, int(x), neg(fmt, int(y)) if s else int(y))
                                for x, y, s in cases])
    assert want == pack_results(fmt, *model_add(fmt, a, b, sub))
    dut = FLOAT_ADD[arch](fmt)
    if arch == "parallel":
        run = run_stream(dut, pack_operands(fmt, a, b, sub))
    else:
        request.getfixturevalue("verilator")
        run = run_stream_verilated(dut, pack_operands(fmt, a, b, sub))
    first, count = _mismatches(run.outputs, want, a, b)
    assert count == 0, f"{count} mismatches, first: {first}"


def test_iterative_latency_table():
    # The documented latency, A + W + 3 for a zero result, else
    # A + W + 4 + (W - L + 1) + (W + 1) * (negated + rounded up + forced), worked out per case.
    fmt = FloatFormat(6, 18)
    W, mid = fmt.man_bits + 3, 32
    one, ulp1 = word(fmt, 0, mid), word(fmt, 0, mid, 1)
    mx = word(fmt, 0, fmt.max_exp, (1 << fmt.frac_bits) - 1)
    rnd = W + 1
    half_ulp = word(fmt, 0, mid - fmt.man_bits)                   # 2**-18 beside 1.0
    cases = [
        (one, one, 0, 0 + W + 4 + 1),                             # carry: L = W
        (one, word(fmt, 0, mid - 1), 0, 1 + W + 4 + 2),           # A = 1, L = W - 1
        (ulp1, one, 1, 0 + W + 4 + (W - 3 + 1)),                  # cancellation: L = 3
        (one, word(fmt, 0, mid - 30), 1, W + W + 4 + 3 + rnd),    # A clamped, L = W - 2; up
        (one, word(fmt, 0, 0), 0, W + W + 4 + 2),                 # a zero is aligned too
        (one, one, 1, 0 + W + 3),                                 # zero result
        (one, word(fmt, 0, mid, 1 << 16), 1, W + 4 + (W + 1) + 3),  # -0.5: L = W - 2
        (mx, mx, 0, W + 4 + 1 + (W + 1)),                         # forced: saturated
        (one, half_ulp, 0, 18 + W + 4 + 2),                       # tie, to even: down
        (ulp1, half_ulp, 0, 18 + W + 4 + 2 + rnd),                # tie, to even: up
    ]
    dut = IterativeFloatAdd(fmt)
    run = run_stream(dut, pack_operands(fmt, *zip(*[c[:3] for c in cases])))
    assert run.latencies == [c[3] for c in cases]
    assert max(c[3] for c in cases) <= dut.latency.cycles == 6 * W + 8


UNITS = [("add_parallel", ParallelFloatAdd), ("add_iterative", IterativeFloatAdd),
         ("mul", FloatMul)]


@pytest.mark.parametrize("name, build", UNITS, ids=[u[0] for u in UNITS])
def test_handshake_gaps_and_backpressure(name, build):
    fmt = FloatFormat(6, 18)
    # The bit-serial adder takes up to 134 cycles an operation: fewer of them.
    a, b, sub = _vectors(fmt, seed=7, n=500 if name == "add_iterative" else 1500)
    dut = build(fmt)
    run = run_stream(dut, pack_operands(fmt, a, b, sub), valid_prob=0.5, ready_prob=0.4,
                     seed=3, vcd_name=f"handshake_{name}")
    model = model_add(fmt, a, b, sub) if name != "mul" else fpmodel.mul(fmt, a, b, flags=True)
    assert run.outputs == pack_results(fmt, *model)     # none lost, duplicated or reordered


@pytest.mark.parametrize("name, build", UNITS[::2], ids=[u[0] for u in UNITS[::2]])
def test_pipelined_units_take_one_operation_per_cycle(name, build):
    fmt = FloatFormat(6, 18)
    a, b, sub = _vectors(fmt, seed=8, n=500)
    dut = build(fmt)
    run = run_stream(dut, pack_operands(fmt, a, b, sub))
    assert run.cycles == len(a) + dut.latency.cycles


def test_iterative_holds_its_result_until_taken():
    fmt = FloatFormat(4, 8)
    a, b, sub = _vectors(fmt, seed=9, n=300)
    dut = IterativeFloatAdd(fmt)
    run = run_stream(dut, pack_operands(fmt, a, b, sub), ready_prob=0.1, seed=1)
    assert run.outputs == pack_results(fmt, *model_add(fmt, a, b, sub))


CONVERSIONS = [
    (FloatFormat(6, 18), FixedFormat(16, 0)), (FloatFormat(6, 18), FixedFormat(2, 14)),
    (FloatFormat(6, 18), FixedFormat(4, 28)), (FloatFormat(6, 18, "truncate"), FixedFormat(4, 28)),
    (FloatFormat(8, 24), FixedFormat(32, 8)), (FloatFormat(4, 8), FixedFormat(16, 0)),
    (FloatFormat(4, 8), FixedFormat(1, 7)),
]
CONV_IDS = [f"{f.describe()}-{q.describe()}" for f, q in CONVERSIONS]


def _fixed_vectors(fixed, rng, n):
    special = [0, 1, -1, 2, 3, fixed.min_int, fixed.max_int, fixed.min_int + 1, fixed.max_int - 1]
    special += [s << k for k in range(fixed.width - 1) for s in (1, -1, 3, -3)
                if fixed.min_int <= s << k <= fixed.max_int]
    return np.array(special + rng.integers(fixed.min_int, fixed.max_int, n,
                                           endpoint=True).tolist(), np.int64)


@pytest.mark.parametrize("fmt, fixed", CONVERSIONS, ids=CONV_IDS)
def test_fixed_to_float_matches_model(fmt, fixed):
    rng = np.random.default_rng(fixed.width)
    ints = _fixed_vectors(fixed, rng, N_RANDOM)
    dut = ParallelFixedToFloat(fixed, fmt)
    run = run_stream(dut, _fixed_inputs(fixed, ints))
    want = pack_results(fmt, *fpmodel.from_fixed(fmt, fixed, ints, flags=True))
    first, count = _mismatches(run.outputs, want, ints, ints)
    assert count == 0, f"{count} mismatches, first: {first}"
    # The magnitude, its leading zeros, the shift, the rounding.
    assert set(run.latencies) == {dut.latency.cycles} == {4} and dut.latency.exact


def _float_words(fmt, fixed, rng):
    """Corner words, words around the fixed range and its resolution (where saturation and
    rounding act), and uniform ones."""
    corners = [w for c in corner_pairs(fmt) for w in c[1:]]
    exps = rng.integers(max(1, fmt.bias - fixed.frac_bits - 3),
                        min(fmt.max_exp, fmt.bias + fixed.int_bits + 2) + 1, N_RANDOM // 2)
    near = [word(fmt, int(rng.integers(2)), int(e), int(rng.integers(1 << fmt.frac_bits)))
            for e in exps]
    uniform = rng.integers(0, 1 << fmt.width, N_RANDOM // 2).tolist()
    return np.array(corners + near + uniform, np.uint64)


def _to_fixed_results(fmt, fixed, words):
    values, saturated = fpmodel.to_fixed(fmt, fixed, words, flags=True)
    return [(int(v) & ((1 << fixed.width) - 1)) | int(s) << fixed.width
            for v, s in zip(values, saturated)], saturated


def _fixed_inputs(fixed, ints):
    return [int(v) & ((1 << fixed.width) - 1) for v in ints]


@pytest.mark.parametrize("fmt, fixed", CONVERSIONS, ids=CONV_IDS)
def test_iterative_fixed_to_float_matches_model(fmt, fixed, verilator):
    # In Verilator (its first conversions in pysim too, below).
    rng = np.random.default_rng(fixed.width + 2)
    ints = _fixed_vectors(fixed, rng, N_RANDOM)
    dut = IterativeFixedToFloat(fixed, fmt)
    run = run_stream_verilated(dut, _fixed_inputs(fixed, ints))
    want = pack_results(fmt, *fpmodel.from_fixed(fmt, fixed, ints, flags=True))
    first, count = _mismatches(run.outputs, want, ints, ints)
    assert count == 0, f"{count} mismatches, first: {first}"
    # One place per cycle: the leading zeros of |v| in fixed.width bits, plus 3 (take,
    # round, show).
    lz = [fixed.width - abs(int(v)).bit_length() if v else 0 for v in ints]
    assert run.latencies == [z + 3 for z in lz]
    assert max(run.latencies) <= dut.latency.cycles == fixed.width + 2


@pytest.mark.parametrize("fmt, fixed", CONVERSIONS, ids=CONV_IDS)
@pytest.mark.parametrize("arch", FLOAT_TO_FIXED)
def test_float_to_fixed_matches_model(fmt, fixed, arch, request):
    words = _float_words(fmt, fixed, np.random.default_rng(fixed.width + 1))
    dut = FLOAT_TO_FIXED[arch](fmt, fixed)
    if arch == "parallel":
        run = run_stream(dut, [int(w) for w in words])
    else:       # in Verilator (its first conversions in pysim too, below)
        request.getfixturevalue("verilator")
        run = run_stream_verilated(dut, [int(w) for w in words])
    want, saturated = _to_fixed_results(fmt, fixed, words)
    first, count = _mismatches(run.outputs, want, words, words)
    assert count == 0, f"{count} mismatches, first: {first}"
    # Saturation must have been exercised wherever the float range exceeds the fixed one.
    assert saturated.any() == (fmt.max_value > fixed.max_int / 2 ** fixed.frac_bits)
    if dut.latency.exact:       # the input, the shift amount, the alignment, the rounding
        assert set(run.latencies) == {dut.latency.cycles} == {4}
    else:
        # The alignment from the exponent field alone, one place per cycle, plus 2.
        exp = (words.astype(np.int64) >> fmt.frac_bits) & fmt.max_exp
        shift = np.clip(exp - fmt.bias + fixed.frac_bits + 2, 0, fixed.width + 1)
        assert run.latencies == (shift + 2).tolist()
        assert max(run.latencies) <= dut.latency.cycles == fixed.width + 3


# The paper's rate and angle conversions, and the small format's.
PREFIX_CONVERSIONS = [CONVERSIONS[0], CONVERSIONS[1], CONVERSIONS[6]]


@pytest.mark.parametrize("fmt, fixed", PREFIX_CONVERSIONS,
                         ids=[f"{f.describe()}-{q.describe()}" for f, q in PREFIX_CONVERSIONS])
def test_iterative_converters_begin_as_in_pysim(fmt, fixed, verilator):
    """The first 300 conversions of each iterative converter's run above in pysim and in
    Verilator: the same results after the same cycles."""
    ints = _fixed_vectors(fixed, np.random.default_rng(fixed.width + 2), N_RANDOM)[:300]
    words = _float_words(fmt, fixed, np.random.default_rng(fixed.width + 1))[:300]
    for dut, inputs in ((lambda: IterativeFixedToFloat(fixed, fmt), _fixed_inputs(fixed, ints)),
                        (lambda: FLOAT_TO_FIXED["iterative"](fmt, fixed),
                         [int(w) for w in words])):
        assert run_stream(dut(), inputs) == run_stream_verilated(dut(), inputs)


def test_iterative_converters_under_backpressure():
    """The bit-serial converters with gaps and a slow sink: no result lost, duplicated or
    reordered, each conversion as many cycles as without them."""
    fmt, fixed = FloatFormat(6, 18), FixedFormat(4, 28)
    rng = np.random.default_rng(32)
    ints = _fixed_vectors(fixed, rng, 600)
    run = run_stream(IterativeFixedToFloat(fixed, fmt), _fixed_inputs(fixed, ints),
                     valid_prob=0.7, ready_prob=0.6, seed=5)
    assert run.outputs == pack_results(fmt, *fpmodel.from_fixed(fmt, fixed, ints, flags=True))
    assert run.latencies == [fixed.width - abs(int(v)).bit_length() + 3 if v else 3
                             for v in ints]
    words = _float_words(fmt, fixed, rng)[::16]
    run = run_stream(FLOAT_TO_FIXED["iterative"](fmt, fixed), [int(w) for w in words],
                     valid_prob=0.7, ready_prob=0.6, seed=6)
    assert run.outputs == _to_fixed_results(fmt, fixed, words)[0]


def test_parallel_converters_under_backpressure():
    """The pipelined converters stall as a whole: with gaps and a slow sink, no result is
    lost, duplicated or reordered."""
    fmt, fixed = FloatFormat(6, 18), FixedFormat(4, 28)
    rng = np.random.default_rng(31)
    ints = _fixed_vectors(fixed, rng, 1500)
    run = run_stream(ParallelFixedToFloat(fixed, fmt), _fixed_inputs(fixed, ints),
                     valid_prob=0.5, ready_prob=0.4, seed=6)
    assert run.outputs == pack_results(fmt, *fpmodel.from_fixed(fmt, fixed, ints, flags=True))
    words = rng.integers(0, 1 << fmt.width, 1500, dtype=np.uint64)
    run = run_stream(ParallelFloatToFixed(fmt, fixed), [int(w) for w in words],
                     valid_prob=0.5, ready_prob=0.4, seed=7)
    assert run.outputs == _to_fixed_results(fmt, fixed, words)[0]


@pytest.mark.parametrize("implementations, args", [
    (FLOAT_ADD, (FloatFormat(6, 18),)),
    (FIXED_TO_FLOAT, (FixedFormat(16, 0), FloatFormat(6, 18))),
    (FLOAT_TO_FIXED, (FloatFormat(6, 18), FixedFormat(2, 14))),
], ids=["add", "fixed_to_float", "float_to_fixed"])
def test_implementations_share_a_signature(implementations, args):
    parallel, iterative = (elaborated(implementations[a](*args))
                           for a in ("parallel", "iterative"))
    assert parallel.signature == iterative.signature
    # The pipelined implementation's latency is exact, the bit-serial one's a bound.
    assert parallel.pipelined and parallel.latency.exact
    assert not iterative.pipelined and not iterative.latency.exact


def test_latency_prints_exact_or_bound():
    fmt = FloatFormat(6, 18)
    assert elaborated(ParallelFloatAdd(fmt)).latency == Latency(6)
    assert elaborated(IterativeFloatAdd(fmt)).latency == Latency(6 * 21 + 8, exact=False)
    assert (str(Latency(3)), str(Latency(134, exact=False))) == ("3", "<= 134")


def test_parameter_errors():
    assert rejection(lambda: ParallelFloatAdd((6, 18))) == (
        TypeError, "fmt must be a FloatFormat, not (6, 18)")
    assert rejection(lambda: FloatMul((6, 18))) == (
        TypeError, "fmt must be a FloatFormat, not (6, 18)")
    assert rejection(lambda: IterativeFixedToFloat(16, FloatFormat())) == (
        TypeError, "fixed must be a FixedFormat, not 16")
    assert rejection(lambda: ParallelFloatToFixed("float", FixedFormat(2, 14))) == (
        TypeError, "fmt must be a FloatFormat, not 'float'")
