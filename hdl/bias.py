"""Gyro bias compensation (paper, "Bias Compensation", eq. 10).

During the initialisation period the vehicle rests on the ground; the mean of ``2**b`` samples
per axis is its bias, formed by a sum and a shift of ``b`` places. The shift is only a change
of the fixed-point position: the bias keeps all its fraction bits ("for precision, the bias
and the corrected angular rates retain all fractional bits"), so a corrected rate is the exact
integer ``(rate << b) - sum``, with ``b`` more fraction bits than the rate. The sum is
:func:`hdl.params.bias_bits`'s ``b`` wide beyond the rate, so it cannot overflow.
"""

from amaranth.hdl import Module, Signal, signed
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .formats import check_int
from .pipeline import saturating_increment


__all__ = ["sample_layout", "BiasSummer"]


def sample_layout(rate_width, dt_width):
    """One sensor data set: three signed rates and the unsigned time increment (the paper's
    generic sensor interface, :class:`hdl.uart_gx1.GX1SensorInterface`)."""
    return data.StructLayout({"rates": data.ArrayLayout(signed(rate_width), 3),
                              "dt": dt_width})


class BiasSummer(wiring.Component):
    """Sums the first ``2**b`` rate samples, then subtracts their mean from every sample.

    Parameters
    ----------
    b : int
        Bias bits, 0..32 (:func:`hdl.params.bias_bits` from the initialisation period).
    rate_width : int
        Width of the signed rates from the sensor interface.
    dt_width : int
        Width of dt, passed through unchanged.
    counter_bits : int
        Width of the ``dropped`` counter (saturating).

    Members
    -------
    i : ``In(stream.Signature(sample_layout(rate_width, dt_width), always_ready=True))``
        The generic sensor interface's data sets; the sensor cannot wait, so a set that
        arrives while ``o`` still holds the last is dropped and counted.
    o : ``Out(stream.Signature(sample_layout(rate_width + b + 1, dt_width)))``
        Corrected rates (``b`` more fraction bits than ``rates``) and dt, once initialised.
    init_done : ``Out(1)``
        The bias is known; samples flow to ``o``.
    remaining : ``Out(range(2**b + 1))``
        Samples still to be summed (``remaining / f`` seconds for the status display).
    dropped : ``Out(counter_bits)``
        Samples lost because ``o`` still held the previous one.
    """
    def __init__(self, b, *, rate_width=21, dt_width=18, counter_bits=16):
        check_int("b", b, 0, 32)
        check_int("rate_width", rate_width, 2, 40)
        check_int("dt_width", dt_width, 1, 40)
        check_int("counter_bits", counter_bits, 1, 32)
        self._b = b
        super().__init__({
            "i": In(stream.Signature(sample_layout(rate_width, dt_width), always_ready=True)),
            "o": Out(stream.Signature(sample_layout(rate_width + b + 1, dt_width))),
            "init_done": Out(1),
            "remaining": Out(range((1 << b) + 1), init=1 << b),
            "dropped": Out(counter_bits),
        })

    @property
    def b(self):
        return self._b

    def elaborate(self, platform):
        m = Module()
        b = self._b
        rates, dt = self.i.payload.rates, self.i.payload.dt
        total = [Signal(signed(len(rates[0]) + b), name=f"sum{k}") for k in range(3)]

        with m.If(self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        with m.If(self.i.valid):
            with m.If(~self.init_done):
                m.d.sync += [s.eq(s + rates[k]) for k, s in enumerate(total)]
                m.d.sync += self.remaining.eq(self.remaining - 1)
                with m.If(self.remaining == 1):
                    m.d.sync += self.init_done.eq(1)
            with m.Elif(self.o.valid & ~self.o.ready):
                saturating_increment(m, self.dropped)
            with m.Else():
                m.d.sync += [
                    self.o.valid.eq(1),
                    self.o.payload.dt.eq(dt),
                    *[self.o.payload.rates[k].eq((rates[k] << b) - s)
                      for k, s in enumerate(total)],
                ]
        return m
