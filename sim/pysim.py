"""pysim helpers shared by the models, the tools and the tests: one simulation set-up (a
clock, the testbenches and processes, and a VCD when asked for), one stream transaction, and
a top level that counts the clock's edges (for testbenches that wait for changes, not
cycles).

A VCD is written for every named run into the folder that ``GYROSTAB_VCD`` names, when it is
set, so that a failing simulation can be opened in a waveform viewer.
"""

import os

from amaranth.hdl import ClockSignal, Elaboratable, Module, Signal
from amaranth.sim import Simulator


__all__ = ["simulate", "transact", "Timestamped"]


def simulate(dut, *testbenches, processes=(), background=(), period=1e-6, vcd_name=None):
    """Run ``dut`` with a clock of ``period`` seconds, the async ``testbenches``, the
    ``processes`` and the ``background`` testbenches, until the testbenches return."""
    sim = Simulator(dut)
    sim.add_clock(period)
    for process in processes:
        sim.add_process(process)
    for testbench in testbenches:
        sim.add_testbench(testbench)
    for testbench in background:
        sim.add_testbench(testbench, background=True)
    vcd_dir = os.environ.get("GYROSTAB_VCD")
    if vcd_dir and vcd_name:
        os.makedirs(vcd_dir, exist_ok=True)
        with sim.write_vcd(os.path.join(vcd_dir, f"{vcd_name}.vcd")):
            sim.run()
    else:
        sim.run()


async def transact(ctx, sink, source, payload):
    """One transaction: offer ``payload`` on the stream ``sink`` until it is taken, then take
    the result from the stream ``source`` in its first valid cycle. Returns the result and
    the cycles from the offer to that first valid cycle (the unit's latency when it was
    ready at once)."""
    ctx.set(source.ready, 1)
    ctx.set(sink.payload, payload)
    ctx.set(sink.valid, 1)
    cycles = 0
    while True:
        _, _, taken = await ctx.tick().sample(sink.ready)
        cycles += 1
        if taken:
            break
    ctx.set(sink.valid, 0)
    while not ctx.get(source.valid):
        await ctx.tick()
        cycles += 1
    result = ctx.get(source.payload)
    await ctx.tick()
    return result, cycles


class Timestamped(Elaboratable):
    """A pysim top level: ``component`` (as submodule ``dut``), ``edges``, the count of the
    clock's rising edges so far, and ``clk``, the clock's level. A testbench woken by a
    change reads from them which cycle it is in (:func:`gyrostab.verilated.pysim_tracer`)."""
    def __init__(self, component):
        self.component = component
        self.edges = Signal(64)
        self.clk = Signal()

    def elaborate(self, platform):
        m = Module()
        m.submodules.dut = self.component
        m.d.sync += self.edges.eq(self.edges + 1)
        m.d.comb += self.clk.eq(ClockSignal())
        return m
