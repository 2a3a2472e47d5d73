"""The 3DM-GX1 inertial interface: packet parser with resynchronisation.

Paper, "Inertial Interface": the FPGA "places the sensor into a continuous data transfer mode,
performs basic error checking, and then ... provides signal conversion". This module holds the
error checking, :class:`GX1PacketParser`, and the signal conversion into the paper's generic
sensor interface, :class:`GX1SensorInterface`; the continuous-mode handshake is still to come
(see the GX1 issue).

The parser's behaviour is that of :class:`sim.gx1.ReferenceParser`, decision for decision: it
searches the received bytes for the header, takes the 23 bytes from there (3DM-GX1 Data
Communications Protocol v3.1: header, nine big-endian words, timer ticks, checksum), and
accepts them if none carried a framing error and the checksum (header + ten words, mod 2**16)
matches. A rejected candidate is counted and only its header byte is dropped, so a good packet
that starts inside a bad one is still found.

Bytes are kept in a circular buffer (a block or distributed RAM), so the search can go back
over a rejected packet without a 23-byte shift register. Checking a candidate takes 24 cycles
and handing out a packet 30 more, far less than the 230 bit times a packet takes on the wire;
the buffer applies back-pressure (``i.ready``) only if it fills.
"""

from fractions import Fraction

from amaranth.hdl import Module, Signal, Cat, Const, Mux, signed
from amaranth.lib import data, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from .formats import check_int
from .uart import rx_layout


__all__ = ["PACKET_LEN", "WORDS", "VECTOR_COMMANDS", "INSTANTANEOUS_VECTORS", "check_header",
           "word_layout", "GX1PacketParser", "GX1SensorInterface",
           "DEFAULT_TICK_PERIOD", "DEFAULT_GYRO_GAIN_SCALE", "tick_scale", "rate_scale"]


PACKET_LEN = 23     # GX1 protocol: header, 9 vector words, timer word, checksum word
WORDS = 10          # the words handed out: magnetometer, accelerometer, angular rate XYZ, ticks
# GX1 protocol: 0x01 raw sensor bits, 0x02 gyro-stabilised vectors, 0x03 instantaneous vectors.
VECTOR_COMMANDS = (0x01, 0x02, 0x03)
INSTANTANEOUS_VECTORS = 0x03        # the paper's choice: rates not blended by the sensor


def check_header(header):
    """Raise :exc:`ValueError` unless ``header`` is one of :data:`VECTOR_COMMANDS`."""
    if header not in VECTOR_COMMANDS:
        raise ValueError("header must be one of "
                         f"{', '.join(f'{c:#04x}' for c in VECTOR_COMMANDS)}, not {header!r}")


# Inertial Interface: "The time scale factor, 0.003 = 3/125 x 2**-3, however, cannot be
# implemented without introducing rounding error" (Table 2). Public drivers state 6.5536 ms
# per tick for the standard firmware, hence a parameter.
DEFAULT_TICK_PERIOD = Fraction(3, 1000)


def tick_scale(bits, tick_period=DEFAULT_TICK_PERIOD):
    """The tick period held as an integer ``q`` of ``bits`` fraction bits (seconds =
    ``q * 2**-bits``), rounded to nearest: ``(q, value in s, relative error)``, exactly.

    Raises
    ------
    ValueError
        If ``bits`` is not a positive integer, ``tick_period`` is not positive, or it rounds
        to zero.
    """
    if not isinstance(bits, int) or isinstance(bits, bool) or bits < 1:
        raise ValueError(f"bits must be a positive integer, not {bits!r}")
    period = Fraction(tick_period)
    if period <= 0:
        raise ValueError(f"tick_period must be positive, not {tick_period!r}")
    q = int(period * (1 << bits) + Fraction(1, 2))     # to nearest, ties up
    if q == 0:
        raise ValueError(f"tick_period {tick_period} rounds to 0 with {bits} fraction bits")
    value = Fraction(q, 1 << bits)
    return q, value, abs(value - period) / period


# 3DM-GX1 protocol: angular rate (rad/s) = raw x GyroGainScale / 32 768 000; with the sensor's
# GyroGainScale of 8500 that is the paper's 17 x 2**-16 ("Inertial Interface"). Some drivers
# use 10000, hence a parameter.
DEFAULT_GYRO_GAIN_SCALE = 8500
_GAIN_DIVISOR = 32_768_000


def rate_scale(frac_bits=16, gain_scale=DEFAULT_GYRO_GAIN_SCALE):
    """The rate gain as an integer ``g`` of ``frac_bits`` fraction bits (rad/s per count =
    ``g * 2**-frac_bits``), rounded to nearest: ``(g, relative error)``, exactly.

    Raises
    ------
    ValueError
        If ``frac_bits`` is not a positive integer, ``gain_scale`` is not positive, or the
        gain rounds to zero.
    """
    if not isinstance(frac_bits, int) or isinstance(frac_bits, bool) or frac_bits < 1:
        raise ValueError(f"frac_bits must be a positive integer, not {frac_bits!r}")
    if not isinstance(gain_scale, int) or isinstance(gain_scale, bool) or gain_scale < 1:
        raise ValueError(f"gain_scale must be a positive integer, not {gain_scale!r}")
    exact = Fraction(gain_scale, _GAIN_DIVISOR)
    g = int(exact * (1 << frac_bits) + Fraction(1, 2))     # to nearest, ties up
    if g == 0:
        raise ValueError(f"gain_scale {gain_scale} rounds to 0 with {frac_bits} fraction bits")
    return g, abs(Fraction(g, 1 << frac_bits) - exact) / exact


def word_layout():
    """Payload of the parser's output: one of a packet's ten words and its index (0-9:
    magnetometer X, Y, Z, accelerometer X, Y, Z, angular rate X, Y, Z, timer ticks)."""
    return data.StructLayout({"word": 16, "index": range(WORDS)})


class GX1PacketParser(wiring.Component):
    """Finds, checks and hands out GX1 vector packets from a stream of received bytes.

    Parameters
    ----------
    header : int
        The packet header to search for: the command put in continuous mode (0x01, 0x02 or
        0x03; the paper's is 0x03, instantaneous vectors).
    depth : int
        Buffer size in bytes, a power of two of at least 32.
    counter_bits : int
        Width of the status counters, which saturate at their maximum.

    Members
    -------
    i : ``In(stream.Signature(rx_layout()))``
        Received bytes with their framing-error flag, as :class:`hdl.uart.UARTReceiver` gives.
    o : ``Out(stream.Signature(word_layout()))``
        The ten words of each good packet, in order.
    good, checksum_errors, framing_errors, skipped : ``Out(counter_bits)``
        Packets accepted; candidates rejected for their checksum; candidates rejected for a
        framing error in one of their bytes; bytes dropped while searching for a header.
    """
    def __init__(self, header=INSTANTANEOUS_VECTORS, *, depth=64, counter_bits=16):
        check_header(header)
        check_int("depth", depth, 32, 1 << 16)
        if depth & (depth - 1):
            raise ValueError(f"depth must be a power of two, not {depth}")
        check_int("counter_bits", counter_bits, 1, 32)
        self._header = header
        self._depth = depth
        super().__init__({
            "i": In(stream.Signature(rx_layout())),
            "o": Out(stream.Signature(word_layout())),
            "good": Out(counter_bits),
            "checksum_errors": Out(counter_bits),
            "framing_errors": Out(counter_bits),
            "skipped": Out(counter_bits),
        })

    @property
    def header(self):
        return self._header

    @property
    def depth(self):
        return self._depth

    def elaborate(self, platform):
        m = Module()
        depth = self._depth
        m.submodules.buffer = buffer = Memory(shape=rx_layout(), depth=depth, init=[])
        wr = buffer.write_port()
        rd = buffer.read_port()

        # Pointers one bit wider than the address, so that full and empty differ.
        ptr_bits = (depth - 1).bit_length() + 1
        head = Signal(ptr_bits)         # next byte to write
        start = Signal(ptr_bits)        # first byte not yet consumed: a header candidate
        avail = Signal(ptr_bits)
        m.d.comb += avail.eq(head - start)

        m.d.comb += [
            self.i.ready.eq(avail != depth),
            wr.addr.eq(head),
            wr.data.eq(self.i.payload),
            wr.en.eq(self.i.valid & self.i.ready),
        ]
        with m.If(wr.en):
            m.d.sync += head.eq(head + 1)

        def count(counter):
            with m.If(~counter.all()):
                m.d.sync += counter.eq(counter + 1)

        k = Signal(range(PACKET_LEN + 1))   # byte offset within the candidate
        total = Signal(16)                  # running checksum
        framing = Signal()
        check_hi = Signal(8)
        byte = rd.data.data
        # The read address: start in SEARCH, HEADER and WAIT, then stepping through the
        # candidate. One incrementing register instead of start + offset adders.
        rp = Signal(ptr_bits - 1)
        m.d.comb += rd.addr.eq(rp)

        def consume(n):
            m.d.sync += [start.eq(start + n), rp.eq(start + n)]
            m.next = "SEARCH"

        with m.FSM():
            with m.State("SEARCH"):
                with m.If(avail != 0):
                    m.next = "HEADER"
            with m.State("HEADER"):
                with m.If(byte == self._header):
                    m.next = "WAIT"
                with m.Else():
                    count(self.skipped)
                    consume(1)
            with m.State("WAIT"):
                with m.If(avail >= PACKET_LEN):
                    m.d.sync += [rp.eq(rp + 1), k.eq(1), total.eq(0), framing.eq(0)]
                    m.next = "VERIFY"
            with m.State("VERIFY"):
                # Address start + k while the byte at k - 1 arrives from the buffer.
                m.d.sync += [rp.eq(rp + 1), k.eq(k + 1)]
                offset = k - 1
                bad_frame = framing | rd.data.frame_error
                m.d.sync += framing.eq(bad_frame)
                with m.If(offset == 0):
                    m.d.sync += total.eq(byte)
                with m.Elif(offset <= 20):
                    # Words are big-endian: odd offsets hold high bytes, even ones low bytes.
                    m.d.sync += total.eq(total + Mux(offset[0], Cat(Const(0, 8), byte), byte))
                with m.Elif(offset == 21):
                    m.d.sync += check_hi.eq(byte)
                with m.Else():
                    with m.If(bad_frame):
                        count(self.framing_errors)
                        consume(1)
                    with m.Elif(total != Cat(byte, check_hi)):
                        count(self.checksum_errors)
                        consume(1)
                    with m.Else():
                        m.d.sync += [k.eq(0), rp.eq(start + 1)]
                        m.next = "READ_HIGH"
            # Hand out word j = k // 2 from bytes 1 + 2j (high) and 2 + 2j (low).
            with m.State("READ_HIGH"):
                m.d.sync += rp.eq(rp + 1)
                m.next = "READ_LOW"
            with m.State("READ_LOW"):
                m.d.sync += check_hi.eq(byte)
                m.next = "EMIT"
            with m.State("EMIT"):
                m.d.comb += [
                    self.o.valid.eq(1),
                    self.o.payload.word.eq(Cat(byte, check_hi)),
                    self.o.payload.index.eq(k >> 1),
                ]
                with m.If(self.o.ready):
                    m.d.sync += [k.eq(k + 2), rp.eq(rp + 1)]
                    with m.If(k == 2 * (WORDS - 1)):
                        count(self.good)
                        consume(PACKET_LEN)
                    with m.Else():
                        m.next = "READ_HIGH"
        return m


# Word indices in a vector packet (GX1 protocol: magnetometer, accelerometer, rate, ticks).
_RATE_X, _TICKS = 6, 9


def _times(value, k):
    """``value * k`` for a constant ``k > 0`` as shifts and adds, one per set bit of ``k``: the
    gains here are small (17, 3), and a MULT18X18 each would be a waste of a scarce block."""
    terms = [value << bit for bit in range(k.bit_length()) if k >> bit & 1]
    total = terms[0]
    for term in terms[1:]:
        total = total + term
    return total


class GX1SensorInterface(wiring.Component):
    """The paper's generic sensor interface ("Inertial Interface"): angular rates in rad/s,
    the time since the last data set in seconds, and a flag when a new set is ready.

    Both conversions are a multiplication by a constant integer (the paper's "simple
    multiplication followed by a shift"; the shift is the fixed-point position):

    * rate = raw x ``rate_gain``, with ``rate_frac_bits`` fraction bits, where
      ``rate_gain = round(gain_scale / 32 768 000 x 2**rate_frac_bits)``: 17 at the defaults,
      the paper's exact 17 x 2**-16 rad/s per count (:func:`sim.gx1.rate_scale`);
    * dt = (ticks - previous ticks, modulo 2**16) x ``tick_scale``, with ``time_scale_bits``
      fraction bits, where ``tick_scale = round(tick_period x 2**time_scale_bits)``: the
      rounding of the paper's Table 2 (:func:`sim.gx1.tick_scale`). The first set after reset
      has no previous one and reports dt = 0.

    The rates are kept in fixed point, with all their fraction bits, for the bias summer (paper,
    "Bias Compensation": "the bias and the corrected angular rates retain all fractional bits").

    Parameters
    ----------
    rate_frac_bits : int
        Fraction bits of the rates (default 16).
    gain_scale : int
        The sensor's GyroGainScale (default 8500; some drivers state 10000).
    tick_period : Fraction or str
        Seconds per timer tick (default 0.003, the paper's; public drivers state 6.5536 ms for
        the standard firmware).
    time_scale_bits : int
        Fraction bits of the tick period and of dt (default 10: Table 2's 2.93 ms, 2.34 %).

    Members
    -------
    i : ``In(stream.Signature(word_layout()))``
        The parser's words; always ready.
    rates : ``Out(ArrayLayout(signed(rate_width), 3))``
        Angular rates X, Y, Z, ``rate_frac_bits`` fraction bits.
    dt : ``Out(dt_width)``
        Time since the last data set, ``time_scale_bits`` fraction bits.
    new : ``Out(1)``
        High for one cycle when ``rates`` and ``dt`` have been updated from a new packet.
    """
    def __init__(self, *, rate_frac_bits=16, gain_scale=DEFAULT_GYRO_GAIN_SCALE,
                 tick_period=DEFAULT_TICK_PERIOD, time_scale_bits=10):
        check_int("rate_frac_bits", rate_frac_bits, 1, 32)
        check_int("time_scale_bits", time_scale_bits, 1, 32)
        self._rate_gain, _ = rate_scale(rate_frac_bits, gain_scale)
        self._tick_scale, _, _ = tick_scale(time_scale_bits, Fraction(tick_period))
        self._rate_frac_bits = rate_frac_bits
        self._time_scale_bits = time_scale_bits
        rate_width = 16 + self._rate_gain.bit_length()
        dt_width = 16 + self._tick_scale.bit_length()
        super().__init__({
            "i": In(stream.Signature(word_layout())),
            "rates": Out(data.ArrayLayout(signed(rate_width), 3)),
            "dt": Out(dt_width),
            "new": Out(1),
        })

    @property
    def rate_gain(self):
        return self._rate_gain

    @property
    def tick_scale(self):
        return self._tick_scale

    @property
    def rate_frac_bits(self):
        return self._rate_frac_bits

    @property
    def time_scale_bits(self):
        return self._time_scale_bits

    def elaborate(self, platform):
        m = Module()
        word, index = self.i.payload.word, self.i.payload.index
        raw = Signal(data.ArrayLayout(signed(16), 3))
        last_ticks = Signal(16)
        have_last = Signal()
        delta = Signal(16)
        m.d.comb += [self.i.ready.eq(1), delta.eq(word - last_ticks)]
        m.d.sync += self.new.eq(0)
        with m.If(self.i.valid):
            for axis in range(3):
                with m.If(index == _RATE_X + axis):
                    m.d.sync += raw[axis].eq(word)
            with m.If(index == _TICKS):
                # The ticks word ends a packet: every field of the new set is in.
                m.d.sync += [
                    last_ticks.eq(word),
                    have_last.eq(1),
                    self.dt.eq(Mux(have_last, _times(delta, self._tick_scale), 0)),
                    self.new.eq(1),
                ]
                for axis in range(3):
                    m.d.sync += self.rates[axis].eq(_times(raw[axis], self._rate_gain))
        return m
