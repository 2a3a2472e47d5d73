"""The Verilator harness of :mod:`gyrostab.verilated` on a small design, against pysim: inputs
set and scheduled, a stream fed and recorded under back-pressure, changes logged, runs that
stop on conditions, an internal signal and a memory word read as probes."""

import random

from amaranth.hdl import Module, Signal, signed
from amaranth.lib import stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out
from amaranth.sim import Simulator

from gyrostab.crosssim import play
from sim.pysim import Timestamped
from gyrostab.verilated import (VerilatedModel, mangle, merge, value_at,
                                pysim_tracer)
from gyrostab.verilog import convert, convert_with_names


class Accumulator(wiring.Component):
    """Adds each input to a running sum, handed on as a stream (one cycle of latency, the
    input stalled while the output waits); counts the input's rising edges on ``pulse``; keeps
    the last four inputs in a memory."""
    def __init__(self):
        super().__init__({"i": In(stream.Signature(signed(12))), "o": Out(stream.Signature(16)),
                          "pulse": In(1, init=1), "edges": Out(8), "new": Out(1)})
        self.total = Signal(16)
        self.history = Memory(shape=12, depth=4, init=[])

    def elaborate(self, platform):
        m = Module()
        m.submodules.history = history = self.history
        write = history.write_port()
        seen, slot = Signal(init=1), Signal(2)
        m.d.sync += seen.eq(self.pulse)
        with m.If(self.pulse & ~seen):
            m.d.sync += self.edges.eq(self.edges + 1)
        m.d.comb += self.i.ready.eq(~self.o.valid | self.o.ready)
        m.d.sync += self.new.eq(0)
        with m.If(self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [self.total.eq(self.total + self.i.payload),
                         self.o.payload.eq(self.total + self.i.payload), self.o.valid.eq(1),
                         self.new.eq(1), slot.eq(slot + 1)]
            m.d.comb += [write.en.eq(1), write.addr.eq(slot), write.data.eq(self.i.payload)]
        return m


ITEMS = [random.Random(1).randrange(-2048, 2048) & 0xfff for _ in range(60)]
PULSE = [(5, 0), (9, 1), (30, 0), (31, 1), (70, 0), (75, 1)]
READY = [(k, int(random.Random(k).random() < 0.6)) for k in range(0, 150, 3)]


def run_pysim(cycles):
    dut = Accumulator()
    taken, outputs = [], []

    async def source(ctx):
        for item in ITEMS:
            ctx.set(dut.i.valid, 1)
            ctx.set(dut.i.payload, item - (item >> 11 << 12))
            await ctx.tick().until(dut.i.ready)
        ctx.set(dut.i.valid, 0)

    async def sink(ctx):
        for cycle in range(cycles):
            _, _, valid, rdy, payload = await ctx.tick().sample(dut.o.valid, dut.o.ready,
                                                                 dut.o.payload)
            if valid and rdy:
                taken.append((cycle, payload))
        outputs.append([ctx.get(dut.history.data[k]) for k in range(4)])

    top = Timestamped(dut)
    sim = Simulator(top)
    sim.add_clock(1e-6)
    # Inputs from processes at whole cycles, as the tracer needs (i.ready follows o.ready).
    sim.add_process(play(dut.o.ready, READY))
    sim.add_process(play(dut.pulse, PULSE))
    logs = pysim_tracer(sim, top, [dut.edges, dut.new, dut.total, dut.i.ready])
    sim.add_testbench(source, background=True)
    sim.add_testbench(sink)
    sim.run()
    return taken, logs, outputs[0]


def test_verilated_model_equals_pysim(verilator):
    dut = Accumulator()
    model = VerilatedModel(dut, probes=[dut.total, "history"])
    assert model.get(dut.pulse) == 1                # inputs start at their init values
    model.schedule(dut.o.ready, READY)
    model.schedule(dut.pulse, PULSE)
    taken = model.record(dut.o)
    logs = [model.trace(v) for v in (dut.edges, dut.new, dut.total, dut.i.ready)]
    model.feed(dut.i, ITEMS)
    assert model.run(1000, fed=True) < 150 and model.queued(dut.i) == 0
    model.run(150)
    want_taken, want_logs, want_history = run_pysim(150)
    assert taken == want_taken and len(taken) > 30
    assert logs == want_logs
    assert [model.get(("history", k)) for k in range(4)] == want_history
    # Stops: at the first change, at a value after the edge, at a value at the edge.
    edges = model.get(dut.edges)
    model.schedule(dut.pulse, [(160, 0), (170, 1)])
    assert model.run(1000, changed=[dut.edges]) == 171
    assert model.get(dut.edges) == edges + 1 and value_at(logs[0], 170) == edges + 1
    model.set(dut.o.ready, 0)
    model.feed(dut.i, [1, 2])
    assert model.run(1000, equal=[(dut.o.valid, 1)]) == 172
    assert model.run(1000, sampled=[(dut.i.ready, 1)]) == 1000     # stalled for good
    model.set(dut.o.ready, 1)
    assert model.run(2000, sampled=[(dut.i.ready, 1)]) == 1001
    assert merge([(0, 1), (5, 2)], [(0, 7), (5, 8), (9, 9)]) == [(0, 1, 7), (5, 2, 8),
                                                                 (9, 2, 9)]


def test_names():
    assert mangle("o__valid$24") == "o___05Fvalid__02424"
    assert mangle("top.link") == "top__02elink"
    dut = Accumulator()
    text, names = convert_with_names(dut)
    assert text == convert(Accumulator())
    assert names[dut.total] == ("top", "total")
