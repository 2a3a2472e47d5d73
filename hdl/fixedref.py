"""Fixed-point reference operators, the paper's point of comparison (Table 3, "Fixed" rows).

The paper compares its float units with a 25-bit fixed-point add (27 slices) and multiply
(53 slices, four MULT18X18s). These two components exist so that the resource report can set
the same comparison beside ours; they keep full precision (a ``width + 1``-bit sum, a
``2 * width``-bit product), use the same stream handshake as :mod:`hdl.fpmath` and have latency
1 (one output register).
"""

from amaranth.hdl import Module, signed
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .formats import check_int
from .pipeline import stall_pipeline


__all__ = ["FixedAdd", "FixedMul"]


class _FixedBinary(wiring.Component):
    latency = 1
    pipelined = True

    def __init__(self, width, result_width):
        check_int("width", width, 2, 62)
        self._width = width
        super().__init__({
            "i": In(stream.Signature(data.StructLayout({
                "a": signed(width), "b": signed(width)}))),
            "o": Out(stream.Signature(signed(result_width))),
        })

    @property
    def width(self):
        return self._width

    def _result(self, a, b):
        raise NotImplementedError

    def elaborate(self, platform):
        m = Module()
        advance = stall_pipeline(m, self.i, self.o, latency=1)
        with m.If(advance):
            m.d.sync += self.o.payload.eq(self._result(self.i.payload.a, self.i.payload.b))
        return m


class FixedAdd(_FixedBinary):
    """Signed fixed-point adder, ``o = a + b`` exactly (``width + 1`` bits); latency 1.

    Parameters
    ----------
    width : int
        Operand width, 2..62 (the paper's comparison uses 25).
    """
    def __init__(self, width=25):   # Table 3: "a 25 bit fixed point implementation"
        super().__init__(width, width + 1)

    def _result(self, a, b):
        return a + b


class FixedMul(_FixedBinary):
    """Signed fixed-point multiplier, ``o = a * b`` exactly (``2 * width`` bits); latency 1.

    Parameters
    ----------
    width : int
        Operand width, 2..62 (the paper's comparison uses 25).
    """
    def __init__(self, width=25):   # Table 3: "a 25 bit fixed point implementation"
        super().__init__(width, 2 * width)

    def _result(self, a, b):
        return a * b
