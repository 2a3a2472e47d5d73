"""The custom floating-point units of the attitude engine ("Calculating Attitude", Table 3).

The paper carries the direction cosine matrix in a float with a 6-bit exponent and an 18-bit
mantissa and runs the matrix product on shared, sequential float hardware because a float
adder is "prohibitively large" (Table 3: 421 slices against 27 for a 25-bit fixed-point add).
This module holds those units, parameterised by a :class:`~hdl.formats.FloatFormat`, each with
two implementations behind one signature where area and time trade:

* the float adder: :class:`ParallelFloatAdd` (the paper's: barrel alignment, add, leading-zero
  normalisation, a 6-stage pipeline) and :class:`IterativeFloatAdd` (minimal area: bit-serial,
  one bit per cycle, at most ``6 (man_bits + 3) + 8`` cycles; the 150 000-cycle frame at
  50 MHz and 333 Hz leaves ample time), both :class:`FloatAddBase`;
* :class:`FloatMul`, four stages, which at the default format uses exactly one MULT18X18;
* the converters of signed fixed point (the rates in, the angles out), with the format's
  rounding, saturating: :class:`ParallelFixedToFloat` and :class:`IterativeFixedToFloat`
  (:class:`FixedToFloatBase`), :class:`ParallelFloatToFixed` and
  :class:`IterativeFloatToFixed` (:class:`FloatToFixedBase`).

:data:`FLOAT_ADD`, :data:`FIXED_TO_FLOAT` and :data:`FLOAT_TO_FIXED` name the implementations
by architecture, ``"parallel"`` or ``"iterative"``.

Handshake (uniform across units)
--------------------------------
Every unit has a sink ``i`` and a source ``o``, both :func:`amaranth.lib.stream.Signature`
streams with ``valid``/``ready``. An operation starts on the cycle its operands transfer
(``i.valid & i.ready``) and its result is offered on ``o`` until it transfers. The
*latency* is the number of clock edges from the input transfer to the first cycle on which the
result is valid; every unit's ``latency`` is a :class:`Latency`, exact for the pipelined units
and a bound for the iterative ones, whose cycles depend on the data. The pipelined units
accept one operation per cycle and stall as a whole while their output is held; the iterative
ones accept a new operation once their result has left. Results carry the flags ``overflow``
(saturated to the largest magnitude) and ``underflow`` (a non-zero result flushed to zero), so
a caller can count or react to them; the float-to-fixed converters have ``saturated``.
"""

from dataclasses import dataclass

from amaranth.hdl import Module, Signal, Const, Mux, Cat, Value, signed
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out
from amaranth.utils import bits_for

from .formats import (FloatFormat, FixedFormat, ROUNDING_MODES, check_float_format,
                      check_fixed_format)
from .pipeline import stall_pipeline


__all__ = [
    "FloatFormat", "FixedFormat", "ROUNDING_MODES",
    "Latency", "operands_layout", "result_layout", "FloatOperation",
    "FloatAddBase", "ParallelFloatAdd", "IterativeFloatAdd", "FloatMul",
    "FixedToFloatBase", "ParallelFixedToFloat", "IterativeFixedToFloat",
    "FloatToFixedBase", "ParallelFloatToFixed", "IterativeFloatToFixed",
    "FLOAT_ADD", "FIXED_TO_FLOAT", "FLOAT_TO_FIXED",
]


@dataclass(frozen=True)
class Latency:
    """Clock edges from an input transfer to the first cycle its result is valid: exactly
    ``cycles`` if ``exact``, else at most ``cycles`` (the cycles depend on the data).

    It prints as the number, or as ``<= cycles`` for a bound.
    """
    cycles: int
    exact: bool = True

    def __str__(self):
        return str(self.cycles) if self.exact else f"<= {self.cycles}"


def operands_layout(fmt):
    """Payload of a two-operand unit: ``a``, ``b`` and ``sub`` (compute ``a - b``; adder only)."""
    return data.StructLayout({"a": fmt.layout, "b": fmt.layout, "sub": 1})


def result_layout(fmt):
    """Payload of a float result with its status flags."""
    return data.StructLayout({"value": fmt.layout, "overflow": 1, "underflow": 1})


def _any(value):
    """``value.any()``, and 0 for an empty slice."""
    return value.any() if len(value) else Const(0)


def _unpack(word):
    """Sign, exponent field and significand (hidden one made explicit; 0 for a zero, whatever
    its fraction field holds)."""
    return word.sign, word.exp, Mux(word.exp.any(), Cat(word.frac, 1), 0)


def _round_pack(m, fmt, result, *, sign, exp, mant, guard, sticky, zero):
    """Drive ``result`` (a :func:`result_layout` view) from a normalised intermediate.

    The value is ``mant.guard sticky * 2**(exp - bias - (man_bits - 1))``: ``mant`` has
    ``man_bits`` bits with its top bit set unless ``zero``, ``guard`` is the first bit below
    it and ``sticky`` the OR of all further bits. ``exp`` is a signed biased exponent wide
    enough to hold under- and overflowed values. ``sign`` must already be the sign wanted for
    a zero result when ``zero``.
    """
    p = fmt.man_bits
    if fmt.rounding == "nearest_even":
        inc = guard & (sticky | mant[0])
    else:
        inc = Const(0)
    rounded = Signal(p + 1)
    exp_r = Signal(signed(len(exp) + 1))
    # A carry out leaves 10...0: fraction 0, exponent + 1. It is told from the operands, and
    # the range checks from ``exp`` and it, beside the incrementer rather than after it
    # (its chain then the exponent's then the compare were a critical path).
    carry = Signal()
    m.d.comb += [
        rounded.eq(mant + inc),
        carry.eq(inc & mant.all()),
        exp_r.eq(exp + carry),
    ]
    overflow = ~zero & Mux(carry, exp >= fmt.max_exp, exp > fmt.max_exp)
    underflow = ~zero & Mux(carry, exp < 0, exp < 1)
    flush = zero | underflow
    m.d.comb += [
        result.overflow.eq(overflow),
        result.underflow.eq(underflow),
        result.value.sign.eq(sign),
        result.value.exp.eq(Mux(overflow, fmt.max_exp, Mux(flush, 0, exp_r))),
        result.value.frac.eq(Mux(overflow, (1 << fmt.frac_bits) - 1,
                                 Mux(flush, 0, rounded[:fmt.frac_bits]))),
    ]


def _add_sub(m, x, y, sub):
    """``x + y`` or, when ``sub``, ``x - y`` (assumed non-negative), on one carry chain."""
    width = max(len(x), len(y)) + 1
    y_ext = Signal(width)
    result = Signal(width)
    m.d.comb += [
        y_ext.eq(y),
        result.eq(x + (y_ext ^ sub.replicate(width)) + sub),
    ]
    return result


def _leading_zeros(m, value):
    """A signal counting the leading zeros of ``value`` (``len(value)`` when it is zero)."""
    count = Signal(range(len(value) + 1))
    expr = Const(len(value))
    for i in range(len(value)):                  # the highest set bit wins: it comes last
        expr = Mux(value[i], len(value) - 1 - i, expr)
    m.d.comb += count.eq(expr)
    return count


class FloatOperation(wiring.Component):
    """A unit on two floats of ``fmt``: the sink ``i`` of :func:`operands_layout`, the source
    ``o`` of :func:`result_layout` (the float adders' and the multiplier's signature)."""
    def __init__(self, fmt=FloatFormat()):
        check_float_format(fmt)
        self._fmt = fmt
        super().__init__({
            "i": In(stream.Signature(operands_layout(fmt))),
            "o": Out(stream.Signature(result_layout(fmt))),
        })

    @property
    def fmt(self):
        return self._fmt


class FloatAddBase(FloatOperation):
    """Float adder/subtractor, ``o = round(a + b)`` or ``round(a - b)`` when ``i.sub``: the
    signature and parameters of :class:`ParallelFloatAdd` and :class:`IterativeFloatAdd`.

    Both keep three extra bits (guard, round, sticky) below the significand, which is enough
    for a correctly rounded sum.

    Parameters
    ----------
    fmt : FloatFormat

    Members
    -------
    i : ``In(stream.Signature(operands_layout(fmt)))``
    o : ``Out(stream.Signature(result_layout(fmt)))``

    Raises
    ------
    TypeError
        If ``fmt`` is not a :class:`FloatFormat`.
    """


class ParallelFloatAdd(FloatAddBase):
    """The paper's float adder: the operands compared by magnitude (cycle 1), ordered, their
    exponent difference formed (cycle 2), the smaller aligned by a barrel shifter (cycle 3),
    the significands added (cycle 4), the sum normalised by a leading-zero count and shifter
    (cycle 5) and rounded (cycle 6): latency exactly 6, one operation per cycle. Parameters
    and members as for :class:`FloatAddBase`.
    """
    #: Six stages: with the comparison and the ordering in one, alignment and sum in one, or
    #: normalisation and rounding in one, each was a critical path of the system
    #: (``gyrostab fmax``).
    latency = Latency(6)
    pipelined = True

    def elaborate(self, platform):
        m = Module()
        fmt = self._fmt
        p = fmt.man_bits
        W = p + 3                       # significand, guard, round, sticky
        advance = stall_pipeline(m, self.i, self.o, latency=self.latency.cycles)

        def stage(**values):
            """Registers, by name, that load ``values`` as the pipeline advances."""
            regs = [Signal(len(Value.cast(v)), name=name) for name, v in values.items()]
            with m.If(advance):
                m.d.sync += [r.eq(v) for r, v in zip(regs, values.values())]
            return regs

        # Stage 1: the operands, the effective sign of b, and which is larger. Comparing
        # {exp, frac} as an integer orders magnitudes (zeros have exp 0).
        a, b = self.i.payload.a, self.i.payload.b
        b_sign = b.sign ^ self.i.payload.sub
        a_big = Cat(a.frac, a.exp) >= Cat(b.frac, b.exp)
        s1_a, s1_b = Signal(fmt.layout), Signal(fmt.layout)
        with m.If(advance):
            m.d.sync += [s1_a.eq(a), s1_b.eq(b)]
        # An exact zero result is -0 only for (-0) + (-0) (IEEE 754).
        s1_a_sign, s1_b_sign, s1_big, s1_zsign = stage(
            s1_a_sign=a.sign, s1_b_sign=b_sign, s1_big=a_big, s1_zsign=a.sign & b_sign)

        # Stage 2: ordered, |x| >= |y|; the exponent difference (beyond W every bit of y is
        # sticky).
        x = Mux(s1_big, s1_a, s1_b)
        y = Mux(s1_big, s1_b, s1_a)
        x_sign = Mux(s1_big, s1_a_sign, s1_b_sign)
        y_sign = Mux(s1_big, s1_b_sign, s1_a_sign)
        x_exp = Mux(s1_big, s1_a.exp, s1_b.exp)
        y_exp = Mux(s1_big, s1_b.exp, s1_a.exp)
        x_word, y_word = Signal(fmt.layout), Signal(fmt.layout)
        m.d.comb += [x_word.eq(x), y_word.eq(y)]
        _, _, x_mant = _unpack(x_word)
        _, _, y_mant = _unpack(y_word)
        diff = Signal(fmt.exp_bits)
        m.d.comb += diff.eq(x_exp - y_exp)
        s2_x, s2_y = Signal(p), Signal(p)
        s2_d = Signal(range(W + 1))
        with m.If(advance):
            m.d.sync += [s2_x.eq(x_mant), s2_y.eq(y_mant), s2_d.eq(Mux(diff > W, W, diff))]
        s2_exp, s2_sub, s2_sign, s2_zsign = stage(
            s2_exp=x_exp, s2_sub=x_sign ^ y_sign, s2_sign=x_sign, s2_zsign=s1_zsign)

        # Stage 3: y aligned; x >= y, so the difference is never negative. y * 2**W shifted
        # by d: its top p + 2 bits are aligned with x's significand, guard and round bits,
        # and everything below them ORs into the sticky bit.
        y_wide = Cat(Const(0, W), s2_y) >> s2_d
        s3_x, s3_y, s3_exp, s3_sub, s3_sign, s3_zsign = stage(
            s3_x=Cat(Const(0, 3), s2_x), s3_y=Cat(_any(y_wide[:W - 2]), y_wide[W - 2:]),
            s3_exp=s2_exp, s3_sub=s2_sub, s3_sign=s2_sign, s3_zsign=s2_zsign)

        # Stage 4: the sum.
        s4_sum, s4_exp, s4_sign, s4_zsign = stage(
            s4_sum=_add_sub(m, s3_x, s3_y, s3_sub), s4_exp=s3_exp, s4_sign=s3_sign,
            s4_zsign=s3_zsign)

        # Stage 5: normalise (leading-zero count and shift).
        carry = s4_sum[W]
        lz = _leading_zeros(m, s4_sum[:W])
        shifted = Signal(W)
        m.d.comb += shifted.eq(s4_sum[:W] << lz)
        mant, guard, sticky = Signal(p), Signal(), Signal()
        exp = Signal(signed(fmt.exp_bits + 2))
        zero, sign = Signal(), Signal()
        with m.If(advance):
            m.d.sync += [zero.eq(~s4_sum.any()), sign.eq(Mux(s4_sum.any(), s4_sign, s4_zsign))]
            with m.If(carry):
                m.d.sync += [
                    mant.eq(s4_sum[4:]), guard.eq(s4_sum[3]), sticky.eq(s4_sum[:3].any()),
                    exp.eq(s4_exp + 1),
                ]
            with m.Else():
                m.d.sync += [
                    mant.eq(shifted[3:]), guard.eq(shifted[2]), sticky.eq(shifted[:2].any()),
                    exp.eq(s4_exp - lz),
                ]
        # Stage 6: round, pack into the output register.
        result = Signal(result_layout(fmt))
        _round_pack(m, fmt, result, sign=sign, exp=exp, mant=mant, guard=guard,
                    sticky=sticky, zero=zero)
        with m.If(advance):
            m.d.sync += self.o.payload.eq(result)
        return m


class IterativeFloatAdd(FloatAddBase):
    """Float adder of minimal area: one full adder works bit-serially.

    The operand with the smaller exponent is shifted right one place per cycle (what falls off
    kept as a sticky bit), ``a - b`` or ``a + b`` is formed LSB first into a ring register,
    negated serially if negative, normalised by rotating the leading one up to the top, rounded
    by a serial incrementer if it rounds up, and saturated or flushed by one more pass if the
    exponent left its range. With ``W = man_bits + 3``, ``A = min(|exp_a - exp_b|, W)`` and
    ``L`` the position of the leading one of ``|a +- b|`` (0..W; W - 1 or W unless operands
    cancel), the latency is ``A + W + 3`` for a zero result and otherwise
    ``A + W + 4 + (W - L + 1) + (W + 1) * (negated + rounded + forced)``, where ``rounded`` is
    1 if the sum rounds up (``"nearest_even"`` only); :attr:`latency` is the bound
    ``6 W + 8``. One operation at a time: a new one is accepted once the result has left.
    Parameters and members as for :class:`FloatAddBase`.
    """
    pipelined = False

    @property
    def latency(self):
        return Latency(6 * (self._fmt.man_bits + 3) + 8, exact=False)

    def elaborate(self, platform):
        m = Module()
        fmt = self._fmt
        p = fmt.man_bits
        W = p + 3                       # significand, guard, round, sticky
        a, b = self.i.payload.a, self.i.payload.b
        b_sign = b.sign ^ self.i.payload.sub
        _, _, a_mant = _unpack(a)
        _, _, b_mant = _unpack(b)
        diff = a.exp - b.exp

        x, y = Signal(W), Signal(W)     # the operands, consumed LSB first
        z = Signal(W + 1)               # the sum, entered at the top; afterwards a ring
        d = Signal(fmt.exp_bits)        # |exp_a - exp_b|: the places to align
        x_small = Signal()              # exp_a < exp_b: x is the operand to align
        big_exp = Signal(fmt.exp_bits)  # max(exp_a, exp_b)
        k = Signal(range(W + 1))        # bit counter of a pass over z
        # Position of the sum's leading one relative to the significand's top, W - 1: the
        # exponent correction of normalisation.
        shift = Signal(signed(bits_for(W) + 1))
        k_shift = Signal.like(shift)
        round_carry = Signal()
        carry, sub, sign, zsign = Signal(), Signal(), Signal(), Signal()
        nonzero, guard, sticky = Signal(), Signal(), Signal()
        overflow, underflow = Signal(), Signal()
        last = k == W

        # One full adder: z = x - y as x + ~y + 1 over W + 1 bits (carry starts at ``sub``).
        y_bit = y[0] ^ sub
        s_bit = x[0] ^ y_bit ^ carry
        s_carry = (x[0] & y_bit) | (x[0] & carry) | (y_bit & carry)

        m.d.comb += k_shift.eq(k - (W - 1))
        exp = Signal(signed(fmt.exp_bits + 2))
        m.d.comb += exp.eq(big_exp + shift + round_carry)

        with m.FSM() as fsm:
            with m.State("IDLE"):
                m.d.comb += self.i.ready.eq(1)
                with m.If(self.i.valid):
                    m.d.sync += [
                        x.eq(Cat(Const(0, 3), a_mant)), y.eq(Cat(Const(0, 3), b_mant)),
                        # |diff| as one's complement plus one, on one carry chain
                        d.eq((diff ^ diff[-1].replicate(len(diff))) + diff[-1]),
                        x_small.eq(diff[-1]),
                        big_exp.eq(Mux(diff[-1], b.exp, a.exp)), round_carry.eq(0),
                        sub.eq(a.sign ^ b_sign), carry.eq(a.sign ^ b_sign),
                        # z = a - b: the sign of a, flipped if the difference is negative.
                        sign.eq(a.sign), zsign.eq(a.sign & b_sign),
                        k.eq(0), nonzero.eq(0), overflow.eq(0), underflow.eq(0),
                    ]
                    m.next = "ALIGN"
            with m.State("ALIGN"):
                # The operand with the smaller exponent moves right, what falls off ORed into
                # its LSB (sticky), until the exponents agree or all of it is sticky.
                with m.If((k != d) & ~last):
                    m.d.sync += k.eq(k + 1)
                    with m.If(x_small):
                        m.d.sync += x.eq(Cat(x[0] | x[1], x[2:]))
                    with m.Else():
                        m.d.sync += y.eq(Cat(y[0] | y[1], y[2:]))
                with m.Else():
                    m.d.sync += k.eq(0)
                    m.next = "ADD"
            with m.State("ADD"):
                # W + 1 bits of x - y, LSB first.
                m.d.sync += [x.eq(x >> 1), y.eq(y >> 1), z.eq(Cat(z[1:], s_bit)),
                             carry.eq(s_carry), k.eq(k + 1)]
                with m.If(s_bit):
                    m.d.sync += [shift.eq(k_shift), nonzero.eq(1)]
                with m.If(last):
                    m.d.sync += k.eq(0)
                    with m.If(sub & s_bit):         # bit W is the sign of a - b
                        m.d.sync += [carry.eq(0), sign.eq(~sign)]
                        m.next = "NEGATE"
                    with m.Elif(nonzero | s_bit):
                        m.next = "NORMALISE"
                    with m.Else():
                        m.next = "DONE"
            with m.State("NEGATE"):
                # Two's complement, serially: bits pass until the first one, then invert.
                flipped = z[0] ^ carry
                m.d.sync += [z.eq(Cat(z[1:], flipped)), carry.eq(carry | z[0]), k.eq(k + 1)]
                with m.If(flipped):
                    m.d.sync += shift.eq(k_shift)
                with m.If(last):
                    m.d.sync += k.eq(0)
                    m.next = "NORMALISE"
            with m.State("NORMALISE"):
                # Rotating left W - L times brings the leading one from L to the top, W; the
                # zeros above it wrap round to the bottom.
                with m.If(z[W]):
                    # k is still 0 from the pass before, as ROUND wants it.
                    m.d.sync += [carry.eq(0), guard.eq(0), sticky.eq(0)]
                    m.next = "CHECK"
                    if fmt.rounding == "nearest_even":
                        # Bits 0-2 are sticky, bit 3 the guard and bit 4 the last place: the
                        # incrementing pass only when rounding up.
                        with m.If(z[3] & (z[0] | z[1] | z[2] | z[4])):
                            m.next = "ROUND"
                with m.Else():
                    m.d.sync += z.eq(Cat(z[-1], z[:-1]))
            with m.State("ROUND"):
                # One more rotation: bits 0-2 are sticky, bit 3 the guard, and from bit 4 (the
                # last place) up the significand passes a serial incrementer.
                c_in = Mux(k == 4, guard & (sticky | z[0]), carry)
                c_out = z[0] & c_in
                m.d.sync += [z.eq(Cat(z[1:], z[0] ^ c_in)), carry.eq(c_out), k.eq(k + 1)]
                with m.If(k < 4):               # bits 0-3 pass through guard into sticky
                    m.d.sync += [guard.eq(z[0]), sticky.eq(sticky | guard)]
                with m.If(last):
                    m.d.sync += round_carry.eq(c_out)   # 1.11..1 rounded up to 10.00..0
                    m.d.sync += k.eq(0)
                    m.next = "CHECK"
            with m.State("CHECK"):
                ov, uf = exp > fmt.max_exp, exp < 1
                m.d.sync += [overflow.eq(ov), underflow.eq(uf)]
                with m.If(ov | uf):
                    m.next = "FORCE"
                with m.Else():
                    m.next = "DONE"
            with m.State("FORCE"):
                # Saturate (all ones) or flush (all zeros) the significand, serially.
                m.d.sync += [z.eq(Cat(z[1:], overflow)), k.eq(k + 1)]
                with m.If(last):
                    m.next = "DONE"
            with m.State("DONE"):
                m.d.comb += self.o.valid.eq(1)
                with m.If(self.o.ready):
                    m.next = "IDLE"
        # One-hot states decode in fewer LUTs than binary ones (Yosys and XST honour this).
        fsm.state.attrs["fsm_encoding"] = "one-hot"

        zero = ~nonzero
        m.d.comb += [
            self.o.payload.value.sign.eq(Mux(zero, zsign, sign)),
            self.o.payload.value.exp.eq(Mux(overflow, fmt.max_exp,
                                            Mux(underflow | zero, 0, exp))),
            self.o.payload.value.frac.eq(z[4:W]),
            self.o.payload.overflow.eq(overflow),
            self.o.payload.underflow.eq(underflow),
        ]
        return m


class FloatMul(FloatOperation):
    """Float multiplier, ``o = round(a * b)``, latency 4 (5 above an 18-bit mantissa), one
    operation per cycle.

    The significand product is formed as
    ``(2**f + a)(2**f + b) = 2**(2f) + 2**f (a + b) + a b`` for ``f = man_bits - 1`` fraction
    bits: only the ``f x f`` product ``a b`` needs a multiplier, so at the default 18-bit
    mantissa one MULT18X18 (a signed 18 x 18 block, i.e. 17 x 17 unsigned) suffices, as in the
    paper's Table 3. The low ``f`` bits of ``a b`` only feed the sticky bit. Above 17 fraction
    bits, ``a b`` is formed from partial products (the low 17 bits of each operand times the
    low 17 of the other on the MULT18X18, the rest beside it) summed in a stage of its own.

    Parameters
    ----------
    fmt : FloatFormat

    Members
    -------
    i : ``In(stream.Signature(operands_layout(fmt)))`` (``sub`` is ignored)
    o : ``Out(stream.Signature(result_layout(fmt)))``
    """
    pipelined = True
    #: The unsigned operand width of a MULT18X18.
    SPLIT = 17

    @classmethod
    def latency_for(cls, fmt):
        """The :attr:`latency` of a multiplier of ``fmt``. Four stages: the operands, the
        product, the normalisation, the rounding (with any two in one, they were a critical
        path of the paper configuration, ``gyrostab fmax``); above :attr:`SPLIT` fraction
        bits, the partial products' sum between the product and the normalisation (the 7/20
        format's critical path otherwise)."""
        return Latency(4 if fmt.frac_bits <= cls.SPLIT else 5)

    @property
    def latency(self):
        return self.latency_for(self._fmt)

    def _product(self, m, advance, x, y):
        """``x * y`` (``f`` bits each) in a register, one stage after ``x`` and ``y``, or two
        when they are wider than a MULT18X18 takes."""
        f, k = len(x), self.SPLIT
        ab = Signal(2 * f)
        if f <= k:
            with m.If(advance):
                m.d.sync += ab.eq(x * y)
            return ab
        low, cross_x, cross_y = Signal(2 * k), Signal(f), Signal(f)
        high = Signal(2 * (f - k))
        with m.If(advance):
            m.d.sync += [low.eq(x[:k] * y[:k]), cross_x.eq(x[k:] * y[:k]),
                         cross_y.eq(x[:k] * y[k:]), high.eq(x[k:] * y[k:])]
            m.d.sync += ab.eq(Cat(low, high) + ((cross_x + cross_y) << k))
        return ab

    def _delay(self, m, advance, value):
        """``value`` after the partial products' stage, if there is one."""
        if self._fmt.frac_bits <= self.SPLIT:
            return value
        delayed = Signal.like(value)
        with m.If(advance):
            m.d.sync += delayed.eq(value)
        return delayed

    def elaborate(self, platform):
        m = Module()
        fmt = self._fmt
        p, f = fmt.man_bits, fmt.frac_bits
        advance = stall_pipeline(m, self.i, self.o, latency=self.latency.cycles)
        # Stage 1: the operands, registered: the MULT18X18 then starts its cycle at a
        # register (behind a caller's operand multiplexers it was a critical path).
        a, b = Signal(fmt.layout), Signal(fmt.layout)
        with m.If(advance):
            m.d.sync += [a.eq(self.i.payload.a), b.eq(self.i.payload.b)]
        # Stage 2: the f x f product (the MULT18X18) and the operands' other terms.
        ab = self._product(m, advance, a.frac, b.frac)
        frac_sum = Signal(f + 1)
        exp_sum = Signal(signed(fmt.exp_bits + 2))
        sign, zero = Signal(), Signal()
        with m.If(advance):
            m.d.sync += [
                frac_sum.eq(a.frac + b.frac),
                exp_sum.eq(a.exp + b.exp - fmt.bias), sign.eq(a.sign ^ b.sign),
                zero.eq((a.exp == 0) | (b.exp == 0)),
            ]
        frac_sum, exp_sum, sign, zero = (self._delay(m, advance, v)
                                         for v in (frac_sum, exp_sum, sign, zero))
        # Stage 3: the product's top bits, normalisation by at most one place.
        high = Signal(p + 1)            # bits 2f .. f of the product, up to 2p - 1
        m.d.comb += high.eq((1 << f) + frac_sum + ab[f:])
        product = Cat(ab[:f], high)     # 2p bits, in [2**(2f), 2**(2f + 2))
        top = product[2 * p - 1]
        mant, guard, sticky = Signal(p), Signal(), Signal()
        exp = Signal(signed(fmt.exp_bits + 2))
        s2_sign, s2_zero = Signal(), Signal()
        with m.If(advance):
            m.d.sync += [exp.eq(exp_sum + top), s2_sign.eq(sign), s2_zero.eq(zero)]
            with m.If(top):
                m.d.sync += [mant.eq(product[p:]), guard.eq(product[p - 1]),
                             sticky.eq(_any(product[:p - 1]))]
            with m.Else():
                m.d.sync += [mant.eq(product[p - 1:2 * p - 1]), guard.eq(product[p - 2]),
                             sticky.eq(_any(product[:p - 2]))]
        # Stage 4: rounding, packed into the output register.
        result = Signal(result_layout(fmt))
        _round_pack(m, fmt, result, sign=s2_sign, exp=exp, mant=mant, guard=guard,
                    sticky=sticky, zero=s2_zero)
        with m.If(advance):
            m.d.sync += self.o.payload.eq(result)
        return m




class _Conversion(wiring.Component):
    """What both directions of conversion hold: the fixed-point and the float format."""
    def __init__(self, fixed, fmt, members):
        self._fixed = fixed
        self._fmt = fmt
        super().__init__(members)

    @property
    def fixed(self):
        return self._fixed

    @property
    def fmt(self):
        return self._fmt


class FixedToFloatBase(_Conversion):
    """Converter from signed fixed point to float, rounding by ``fmt.rounding``: the signature
    and parameters of :class:`ParallelFixedToFloat` and :class:`IterativeFixedToFloat`, which
    round alike.

    Parameters
    ----------
    fixed : FixedFormat
        Format of the input.
    fmt : FloatFormat
        Format of the result; out-of-range values saturate or flush as the format defines.

    Members
    -------
    i : ``In(stream.Signature(signed(fixed.width)))``
    o : ``Out(stream.Signature(result_layout(fmt)))``

    Raises
    ------
    TypeError
        If ``fixed`` is not a :class:`FixedFormat` or ``fmt`` not a :class:`FloatFormat`.
    """
    def __init__(self, fixed, fmt=FloatFormat()):
        check_fixed_format(fixed)
        check_float_format(fmt)
        super().__init__(fixed, fmt, {
            "i": In(stream.Signature(signed(fixed.width))),
            "o": Out(stream.Signature(result_layout(fmt))),
        })

    def _magnitude(self, m):
        """``(mag, norm)``: the input's magnitude, and a register for it normalised (its
        leading one at the top, two bits below it for rounding)."""
        p, n = self._fmt.man_bits, self._fixed.width
        norm = Signal(max(n, p) + 2, reset_less=True)
        v = self.i.payload
        mag = Signal(n)                 # |v| <= 2**(n-1) fits n unsigned bits
        # |v| as (v ^ s) + s, on one carry chain.
        m.d.comb += mag.eq((v.as_unsigned() ^ v[-1].replicate(n)) + v[-1])
        return mag, norm

    def _round(self, m, norm, shifts, *, sign, zero):
        """The result for ``norm``, the magnitude shifted left by ``shifts`` places."""
        fmt, fixed = self._fmt, self._fixed
        p, top = fmt.man_bits, len(norm)
        exp = Signal(signed(max(bits_for(fixed.width + fmt.bias), fmt.exp_bits) + 2))
        result = Signal(result_layout(fmt))
        m.d.comb += exp.eq((fixed.width - 1 - fixed.frac_bits + fmt.bias) - shifts)
        _round_pack(m, fmt, result, sign=sign, exp=exp, mant=norm[top - p:],
                    guard=norm[top - p - 1], sticky=_any(norm[:top - p - 1]), zero=zero)
        return result


class ParallelFixedToFloat(FixedToFloatBase):
    """Fixed-to-float converter normalising with a leading-zero count and a barrel shifter:
    latency exactly 4 (the magnitude, its leading zeros, the shift, the rounding), one
    conversion per cycle. Parameters and members as for :class:`FixedToFloatBase`.
    """
    #: Four stages: in two (magnitude and count, then shift and rounding) each was a critical
    #: path of the system (``gyrostab fmax``).
    latency = Latency(4)
    pipelined = True

    def elaborate(self, platform):
        m = Module()
        n = self._fixed.width
        mag, norm = self._magnitude(m)
        advance = stall_pipeline(m, self.i, self.o, latency=self.latency.cycles)
        s1_mag, s1_sign = Signal(n), Signal()
        s2_mag, s2_sign = Signal(n), Signal()
        s2_lz = Signal(range(n + 1))
        s3_lz, s3_sign, s3_zero = Signal.like(s2_lz), Signal(), Signal()
        lz = _leading_zeros(m, s1_mag)
        with m.If(advance):
            m.d.sync += [
                s1_mag.eq(mag), s1_sign.eq(self.i.payload < 0),
                s2_mag.eq(s1_mag), s2_sign.eq(s1_sign), s2_lz.eq(lz),
                norm.eq((s2_mag << s2_lz) << (len(norm) - n)),
                s3_lz.eq(s2_lz), s3_sign.eq(s2_sign), s3_zero.eq(s2_mag == 0),
            ]
        result = self._round(m, norm, s3_lz, sign=s3_sign, zero=s3_zero)
        with m.If(advance):
            m.d.sync += self.o.payload.eq(result)
        return m


class IterativeFixedToFloat(FixedToFloatBase):
    """Fixed-to-float converter of minimal area: it shifts the magnitude left one place per
    cycle until its leading one is at the top, then rounds into an output register. Latency
    ``lz + 3`` for a value with ``lz`` leading zeros in ``fixed.width`` bits (3 for zero);
    :attr:`latency` is the bound ``fixed.width + 2``. One conversion at a time. Parameters
    and members as for :class:`FixedToFloatBase`.
    """
    pipelined = False

    @property
    def latency(self):
        return Latency(self._fixed.width + 2, exact=False)

    def elaborate(self, platform):
        m = Module()
        n = self._fixed.width
        mag, norm = self._magnitude(m)
        shifts = Signal(range(n + 1))
        sign, zero = Signal(), Signal()
        result = self._round(m, norm, shifts, sign=sign, zero=zero)
        top = len(norm)
        with m.FSM():
            with m.State("IDLE"):
                m.d.comb += self.i.ready.eq(1)
                with m.If(self.i.valid):
                    m.d.sync += [norm.eq(mag << (top - n)), shifts.eq(0),
                                 sign.eq(self.i.payload < 0), zero.eq(self.i.payload == 0)]
                    m.next = "SHIFT"
            with m.State("SHIFT"):
                with m.If(zero | norm[top - 1]):
                    m.next = "ROUND"
                with m.Else():
                    m.d.sync += [norm.eq(norm << 1), shifts.eq(shifts + 1)]
            with m.State("ROUND"):
                # A register after the rounding: from the shift count through the exponent
                # and the rounding into a caller's register file was the minimal
                # configuration's critical path.
                m.d.sync += self.o.payload.eq(result)
                m.next = "DONE"
            with m.State("DONE"):
                m.d.comb += self.o.valid.eq(1)
                with m.If(self.o.ready):
                    m.next = "IDLE"
        return m


class FloatToFixedBase(_Conversion):
    """Converter from float to signed fixed point, rounding by ``fmt.rounding``, saturating:
    the signature and parameters of :class:`ParallelFloatToFixed` and
    :class:`IterativeFloatToFixed`, which round alike.

    A magnitude beyond the fixed range gives the most positive or most negative word and
    raises ``saturated`` with the result.

    Parameters
    ----------
    fmt : FloatFormat
        Format of the input.
    fixed : FixedFormat
        Format of the result.

    Members
    -------
    i : ``In(stream.Signature(fmt.layout))``
    o : ``Out(stream.Signature(StructLayout({"value": signed(fixed.width), "saturated": 1})))``

    Raises
    ------
    TypeError
        If ``fmt`` is not a :class:`FloatFormat` or ``fixed`` not a :class:`FixedFormat`.
    """
    def __init__(self, fmt, fixed):
        check_float_format(fmt)
        check_fixed_format(fixed)
        super().__init__(fixed, fmt, {
            "i": In(stream.Signature(fmt.layout)),
            "o": Out(stream.Signature(data.StructLayout({
                "value": signed(fixed.width), "saturated": 1}))),
        })

    def _alignment(self, m, word=None):
        """``(sign, mant, shift, too_big, wide)``: the sign and significand of the input (or
        of ``word``), the left shift that aligns the significand for rounding unless the value
        is ``too_big`` for the fixed range, and a register for the aligned significand."""
        fmt, fixed = self._fmt, self._fixed
        p, n = fmt.man_bits, fixed.width
        sign, exp, mant = _unpack(self.i.payload if word is None else word)
        # value * 2**frac_bits = mant * 2**s with s = exp - bias - (p-1) + frac_bits. The
        # product mant << (s + p + 1) holds the integer part above p + 1 fraction places;
        # below s = -(p+1) everything rounds to zero, above s = n - p everything saturates.
        amount = Signal(signed(max(fmt.exp_bits, bits_for(n + p)) + 3))
        m.d.comb += amount.eq(exp - fmt.bias + fixed.frac_bits + 2)
        too_big = amount > n + 1
        shift = Mux(amount < 0, 0, Mux(too_big, n + 1, amount[:bits_for(n + 1)]))
        wide = Signal(p + 2 + n, reset_less=True)
        return sign, mant, shift, too_big, wide

    def _rounding(self, wide, sign, too_big):
        """``(q, inc, saturated)`` for ``wide``, the aligned significand (``man_bits + 1``
        fraction places): the integer magnitude, the rounding increment, and whether the
        rounded value saturates."""
        fmt, p, n = self._fmt, self._fmt.man_bits, self._fixed.width
        q = wide[p + 1:]                 # n + 1 bits of integer magnitude
        guard, sticky = wide[p], _any(wide[:p])
        if fmt.rounding == "nearest_even":
            inc = guard & (sticky | q[0])
        else:
            inc = Const(0)
        # The rounded magnitude q + inc saturates above 2**(n-1) - 1 (positive) or 2**(n-1)
        # (negative); both tests read q and inc, beside the one carry chain that forms
        # +-(q + inc) = (q ^ sign) + (inc ^ sign) (a rounding, a comparison and a negation
        # one after the other were a critical path).
        high, low = q[n - 1:], q[:n - 1]
        over_pos = high.any() | (low.all() & inc)
        over_neg = q[n:].any() | (q[n - 1] & (low.any() | inc))
        return q, inc, too_big | Mux(sign, over_neg, over_pos)

    def _round_saturate(self, m, wide, sign, too_big):
        """The result for ``wide``, the aligned significand (``man_bits + 1`` fraction
        places)."""
        n = self._fixed.width
        result = Signal(self.o.payload.shape())
        q, inc, saturated = self._rounding(wide, sign, too_big)
        value = Signal(signed(n))
        m.d.comb += value.eq((q[:n] ^ sign.replicate(n)) + (inc ^ sign))
        limit = Mux(sign, Const(-(1 << (n - 1)), signed(n)), Const((1 << (n - 1)) - 1, signed(n)))
        m.d.comb += [result.value.eq(Mux(saturated, limit, value)),
                     result.saturated.eq(saturated)]
        return result


class ParallelFloatToFixed(FloatToFixedBase):
    """Float-to-fixed converter aligning the significand with a barrel shifter: latency
    exactly 4 (the input, the shift amount, the alignment, then the rounding and saturation),
    one conversion per cycle. Parameters and members as for :class:`FloatToFixedBase`.
    """
    #: Four stages: the shift amount and the shift in one, then the caller's operand
    #: multiplexer and the shift amount in one, were the paper configuration's critical path
    #: (``gyrostab fmax``).
    latency = Latency(4)
    pipelined = True

    def elaborate(self, platform):
        m = Module()
        advance = stall_pipeline(m, self.i, self.o, latency=self.latency.cycles)
        word = Signal(self._fmt.layout)
        with m.If(advance):
            m.d.sync += word.eq(self.i.payload)
        sign, mant, shift, too_big, wide = self._alignment(m, word)
        s1_mant = Signal.like(mant)
        s1_shift = Signal(range(self._fixed.width + 2))
        s1_sign, s1_big = Signal(), Signal()
        out_sign, out_big = Signal(), Signal()
        with m.If(advance):
            m.d.sync += [s1_mant.eq(mant), s1_shift.eq(shift), s1_sign.eq(sign),
                         s1_big.eq(too_big),
                         wide.eq(s1_mant << s1_shift), out_sign.eq(s1_sign),
                         out_big.eq(s1_big)]
        result = self._round_saturate(m, wide, out_sign, out_big)
        with m.If(advance):
            m.d.sync += self.o.payload.eq(result)
        return m


class IterativeFloatToFixed(FloatToFixedBase):
    """Float-to-fixed converter of minimal area: it shifts the significand one place per
    cycle. Latency ``shift + 2``, where ``shift``, the alignment, is
    ``exp - bias + fixed.frac_bits + 2`` clamped to ``0 .. fixed.width + 1``;
    :attr:`latency` is the bound ``fixed.width + 3``. One conversion at a time. Parameters
    and members as for :class:`FloatToFixedBase`.
    """
    pipelined = False

    @property
    def latency(self):
        return Latency(self._fixed.width + 3, exact=False)

    def elaborate(self, platform):
        m = Module()
        n = self._fixed.width
        sign, mant, shift, too_big, wide = self._alignment(m)
        out_sign, out_big = Signal(), Signal()
        left = Signal(range(n + 2))
        # The rounding increment and the saturation registered as the alignment ends: the
        # limit then enters the one carry chain as its operand (q with its low bits set and
        # its top bit clear, no increment) instead of a multiplexer after it.
        q, round_up, saturates = self._rounding(wide, out_sign, out_big)
        inc, saturated = Signal(), Signal()
        operand = Cat(q[:n - 1] | saturated.replicate(n - 1), q[n - 1] & ~saturated)
        # The result in every state (it counts only in DONE): gated, it took a LUT a bit.
        m.d.comb += [
            self.o.payload.value.eq((operand ^ out_sign.replicate(n))
                                    + (~saturated & (inc ^ out_sign))),
            self.o.payload.saturated.eq(saturated),
        ]
        with m.FSM():
            with m.State("IDLE"):
                m.d.comb += self.i.ready.eq(1)
                with m.If(self.i.valid):
                    m.d.sync += [wide.eq(mant), left.eq(shift), out_sign.eq(sign),
                                 out_big.eq(too_big)]
                    m.next = "SHIFT"
            with m.State("SHIFT"):
                with m.If(left == 0):
                    m.d.sync += [inc.eq(round_up), saturated.eq(saturates)]
                    m.next = "DONE"
                with m.Else():
                    m.d.sync += [wide.eq(wide << 1), left.eq(left - 1)]
            with m.State("DONE"):
                m.d.comb += self.o.valid.eq(1)
                with m.If(self.o.ready):
                    m.next = "IDLE"
        return m


#: The implementations of each unit, by architecture: an engine picks its units by class, a
#: test or benchmark can run over every implementation.
FLOAT_ADD = {"parallel": ParallelFloatAdd, "iterative": IterativeFloatAdd}
FIXED_TO_FLOAT = {"parallel": ParallelFixedToFloat, "iterative": IterativeFixedToFloat}
FLOAT_TO_FIXED = {"parallel": ParallelFloatToFixed, "iterative": IterativeFloatToFixed}

