"""The 3DM-GX1 inertial interface: packet parser with resynchronisation.

Paper, "Inertial Interface": the FPGA "places the sensor into a continuous data transfer mode,
performs basic error checking, and then ... provides signal conversion". This module holds the
error checking, :class:`GX1PacketParser`; the continuous-mode handshake, the conversions and the
generic sensor interface are still to come (see the GX1 issue).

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

from amaranth.hdl import Module, Signal, Cat, Const, Mux
from amaranth.lib import data, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from .formats import check_int
from .uart import rx_layout


__all__ = ["PACKET_LEN", "WORDS", "word_layout", "GX1PacketParser"]


PACKET_LEN = 23     # GX1 protocol: header, 9 vector words, timer word, checksum word
WORDS = 10          # the words handed out: magnetometer, accelerometer, angular rate XYZ, ticks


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
    def __init__(self, header=0x03, *, depth=64, counter_bits=16):
        if header not in (0x01, 0x02, 0x03):
            raise ValueError(f"header must be 0x01, 0x02 or 0x03, not {header!r}")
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
