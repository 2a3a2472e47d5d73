"""8N1 asynchronous serial receiver and transmitter for the 3DM-GX1's RS-232 link.

The paper's FPGA "establishes serial port communications" with the sensor ("Inertial
Interface"); this is that port, below the GX1 protocol of :mod:`hdl.uart_gx1`. Both
directions run from one bit period of ``divisor`` clock cycles, computed and checked by
:func:`hdl.params.baud_divisor` from the clock frequency and the baud rate.

* :class:`UARTReceiver` passes the pin through a two-stage synchroniser, validates the start
  bit half a bit after the falling edge (shorter low glitches are ignored), samples every bit
  in its middle, and delivers ``data`` with a ``frame_error`` flag (stop bit low) on a stream.
  After a framing error it waits for the line to go idle (high) before it looks for the next
  start bit, so a held-low line (a break) yields one error, not a byte per bit time. A byte
  that completes while the previous one has not been taken is dropped and ``overrun`` pulses,
  so that the parser above can count it.
* :class:`UARTTransmitter` sends start bit, 8 data bits LSB first and a stop bit from a stream
  of bytes, back to back: one byte per ``10 * divisor`` cycles.
"""

from amaranth.hdl import Module, Signal, Cat, Const
from amaranth.lib import data, stream, wiring
from amaranth.lib.cdc import FFSynchronizer
from amaranth.lib.wiring import In, Out

from .formats import check_int
from .params import MIN_DIVISOR


__all__ = ["rx_layout", "UARTReceiver", "UARTTransmitter"]


def rx_layout():
    """Payload of the receiver's stream: the byte and whether its stop bit was low."""
    return data.StructLayout({"data": 8, "frame_error": 1})


class _BitTimer:
    """A down-counter that strobes ``done`` when it reaches zero; ``start(n)`` reloads it so
    that ``done`` comes ``n`` cycles later."""
    def __init__(self, m, divisor):
        self._m = m
        self.count = Signal(range(divisor))
        self.done = self.count == 0
        with m.If(~self.done):
            m.d.sync += self.count.eq(self.count - 1)

    def start(self, cycles):
        self._m.d.sync += self.count.eq(cycles - 1)


class UARTReceiver(wiring.Component):
    """8N1 receiver.

    Parameters
    ----------
    divisor : int
        Bit period in clock cycles (see :func:`hdl.params.baud_divisor`), at least
        :data:`hdl.params.MIN_DIVISOR`.

    Members
    -------
    rx : ``In(1)``
        The serial line, asynchronous to the clock, idle high.
    o : ``Out(stream.Signature(rx_layout()))``
        Received bytes, each held until taken.
    overrun : ``Out(1)``
        Pulses for one cycle when a byte is dropped because ``o`` still holds the previous one.
    """
    def __init__(self, divisor):
        check_int("divisor", divisor, MIN_DIVISOR, 1 << 24)
        self._divisor = divisor
        super().__init__({
            "rx": In(1, init=1),
            "o": Out(stream.Signature(rx_layout())),
            "overrun": Out(1),
        })

    @property
    def divisor(self):
        return self._divisor

    def elaborate(self, platform):
        m = Module()
        line = Signal(init=1)
        m.submodules.sync_rx = FFSynchronizer(self.rx, line, init=1)
        timer = _BitTimer(m, self._divisor)
        shreg = Signal(8)
        bit = Signal(range(8))

        with m.If(self.o.ready):
            m.d.sync += self.o.valid.eq(0)

        def deliver(frame_error):
            with m.If(self.o.valid & ~self.o.ready):
                m.d.comb += self.overrun.eq(1)
            with m.Else():
                m.d.sync += [
                    self.o.valid.eq(1),
                    self.o.payload.data.eq(shreg),
                    self.o.payload.frame_error.eq(frame_error),
                ]

        with m.FSM():
            with m.State("IDLE"):
                with m.If(~line):
                    timer.start(self._divisor // 2)
                    m.next = "START"
            with m.State("START"):
                with m.If(timer.done):
                    with m.If(~line):               # still low mid-bit: a real start bit
                        timer.start(self._divisor)
                        m.d.sync += bit.eq(0)
                        m.next = "DATA"
                    with m.Else():                  # a glitch
                        m.next = "IDLE"
            with m.State("DATA"):
                with m.If(timer.done):
                    timer.start(self._divisor)
                    m.d.sync += [shreg.eq(Cat(shreg[1:], line)), bit.eq(bit + 1)]
                    with m.If(bit == 7):
                        m.next = "STOP"
            with m.State("STOP"):
                with m.If(timer.done):
                    deliver(frame_error=~line)
                    with m.If(line):
                        m.next = "IDLE"
                    with m.Else():
                        m.next = "BREAK"
            with m.State("BREAK"):
                with m.If(line):
                    m.next = "IDLE"
        return m


class UARTTransmitter(wiring.Component):
    """8N1 transmitter.

    Parameters
    ----------
    divisor : int
        Bit period in clock cycles (see :func:`hdl.params.baud_divisor`), at least
        :data:`hdl.params.MIN_DIVISOR`.

    Members
    -------
    i : ``In(stream.Signature(8))``
        Bytes to send; one is taken whenever the previous frame has been sent.
    tx : ``Out(1)``
        The serial line, registered, idle high.
    """
    def __init__(self, divisor):
        check_int("divisor", divisor, MIN_DIVISOR, 1 << 24)
        self._divisor = divisor
        super().__init__({
            "i": In(stream.Signature(8)),
            "tx": Out(1, init=1),
        })

    @property
    def divisor(self):
        return self._divisor

    def elaborate(self, platform):
        m = Module()
        timer = _BitTimer(m, self._divisor)
        frame = Signal(9)               # the bits still to send after the start bit, LSB first
        left = Signal(range(10))
        idle = timer.done & (left == 0)

        m.d.comb += self.i.ready.eq(idle)
        with m.If(idle & self.i.valid):
            timer.start(self._divisor)
            m.d.sync += [
                self.tx.eq(0),                              # start bit
                frame.eq(Cat(self.i.payload, Const(1, 1))),  # data, stop bit
                left.eq(9),
            ]
        with m.Elif(timer.done & (left != 0)):
            timer.start(self._divisor)
            m.d.sync += [self.tx.eq(frame[0]), frame.eq(frame >> 1), left.eq(left - 1)]
        return m
