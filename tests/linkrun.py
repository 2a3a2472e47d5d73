"""Harness for the sensor link with the GX1 emulator on its pins, in pysim or in Verilator.

The clock is reduced to 5 cycles per bit at 115200 baud (576 kHz), the smallest divisor the
receiver accepts, so that seconds of sensor traffic simulate in tens of seconds.
"""

import bisect
import random
from fractions import Fraction

from amaranth.sim import Simulator

from gyrostab.cosim import GX1Pins
from sim.pysim import Timestamped
from gyrostab.verilated import (VerilatedModel, outputs as output_ports,
                                pysim_tracer, value_at)
from hdl.params import WORDS


BAUD = 115200
CLK = 5 * BAUD                          # 576 kHz: 5 cycles per bit


class Run:
    """What a link run showed: packets (word lists), sensor sets (rates, dt) at each ``new``,
    ``sensor_fault`` changes as ``(value, len(emulator.log))``, and the final counters."""
    def __init__(self):
        self.words, self.sets, self.fault_changes, self.counters = [], [], [], {}

    @property
    def packets(self):
        assert [i for i, _ in self.words] == list(range(WORDS)) * (len(self.words) // WORDS)
        return [[w for _, w in self.words[k:k + WORDS]]
                for k in range(0, len(self.words), WORDS)]


#: The counters and flags a run reads at its end.
COUNTERS = ("good", "checksum_errors", "framing_errors", "skipped", "timeouts", "overruns",
            "streaming", "sensor_fault")

#: Quiet time at the end of a run, in which the emulator finishes the segment it was sending
#: (a packet with a garbage burst: 52 bytes, 4.5 ms) and the gateware what it received.
QUIET = Fraction(1, 100)


def run_link(dut, emulator, seconds, *, outputs=False):
    """Simulate ``dut`` with ``emulator`` on its pins: the emulator starts nothing new after
    ``seconds``, and the run ends :data:`QUIET` later. With ``outputs``, ``run.outputs`` logs
    every output port's changes (:func:`gyrostab.verilated.pysim_tracer`)."""
    run = Run()
    emulator.stop_at(seconds)

    async def words(ctx):
        while True:
            await ctx.posedge(dut.raw.valid)
            run.words.append((ctx.get(dut.raw.payload.index), ctx.get(dut.raw.payload.word)))

    async def sets(ctx):
        while True:
            await ctx.posedge(dut.o.valid)
            sample = ctx.get(dut.o.payload)
            run.sets.append(([sample.rates[a] for a in range(3)], sample.dt))

    async def status(ctx):
        while True:
            value, = await ctx.changed(dut.sensor_fault)
            run.fault_changes.append((value, len(emulator.log)))

    async def main(ctx):
        await ctx.delay(run_cycles(seconds) * 1e-6)
        for name in COUNTERS:
            run.counters[name] = ctx.get(getattr(dut, name))

    top = Timestamped(dut) if outputs else dut
    sim = Simulator(top)
    sim.add_clock(1e-6)
    emulator.add_to(sim, rx=dut.rx, tx=dut.tx)
    if outputs:
        run.outputs = pysim_tracer(sim, top, list(output_ports(dut).values()))
    for bench in (words, sets, status):
        sim.add_testbench(bench, background=True)
    sim.add_testbench(main)
    sim.run()
    return run


def run_link_verilated(dut, emulator, seconds, *, outputs=False):
    """:func:`run_link` on the emitted Verilog in Verilator: the same emulator on the pins,
    the same observations at the same moments (a word at each rising edge of ``raw.valid``, a
    set at each of ``o.valid``, ``sensor_fault``'s changes with the segments begun by then)."""
    run = Run()
    emulator.stop_at(seconds)
    model = VerilatedModel(dut)
    pins = GX1Pins(model, emulator, rx=dut.rx, tx=dut.tx)
    logs = {name: model.trace(value) for name, value in (
        ("raw_valid", dut.raw.valid), ("raw", dut.raw.payload), ("new", dut.o.valid),
        ("sample", dut.o.payload), ("sensor_fault", dut.sensor_fault))}
    if outputs:
        run.outputs = [model.trace(port) for port in output_ports(dut).values()]
    pins.run(run_cycles(seconds))
    rises = {name: [c for c, v in logs[name] if v] for name in ("raw_valid", "new")}
    words, samples = dut.raw.payload.shape(), dut.o.payload.shape()
    for cycle in rises["raw_valid"]:
        raw = words.from_bits(value_at(logs["raw"], cycle))
        run.words.append((raw.index, raw.word))
    for cycle in rises["new"]:
        sample = samples.from_bits(value_at(logs["sample"], cycle))
        run.sets.append(([sample.rates[a] for a in range(3)], sample.dt))
    starts = [segment.start for segment in emulator.log]
    for cycle, value in logs["sensor_fault"][1:]:
        run.fault_changes.append((value, bisect.bisect_right(starts, cycle)))
    for name in COUNTERS:
        run.counters[name] = model.get(getattr(dut, name))
    return run


def run_cycles(seconds):
    """The cycles :func:`run_link` simulates for a run of ``seconds``."""
    return round((Fraction(seconds) + QUIET) * CLK)


def streamed_packets(emulator):
    """The packet segments the emulator sent while the gateware streamed: after each reply,
    up to the next silence."""
    packets, streaming = [], False
    for segment in emulator.log:
        if segment.kind == "reply":
            streaming = True
        elif segment.kind == "silence":
            streaming = False
        elif streaming:
            packets.append(segment)
    return packets


def parser_input(emulator):
    """The bytes the parser must have received, those of :func:`streamed_packets`, with
    the indices of the bytes with a framing error."""
    data, errors = bytearray(), []
    for segment in streamed_packets(emulator):
        for byte, frame_error in segment.wire:
            if frame_error:
                errors.append(len(data))
            data.append(byte)
    return bytes(data), errors


def check_sets(dut, run):
    """Rates and dt at every ``new`` equal the exact conversion of the delivered words."""
    gain = Fraction(8500, 32_768_000)                   # GX1 protocol, GyroGainScale 8500
    rate_lsb = Fraction(1, 1 << dut.sensor.rate_frac_bits)
    packets = run.packets
    assert len(run.sets) == len(packets)
    for k, (words, (rates, dt)) in enumerate(zip(packets, run.sets)):
        raw = [w - (1 << 16) if w & 0x8000 else w for w in words[6:9]]
        assert [r * rate_lsb for r in rates] == [c * gain for c in raw]
        delta = 0 if k == 0 else (words[9] - packets[k - 1][9]) % (1 << 16)
        assert dt == delta * dut.sensor.tick_scale


def random_rates(seed):
    rng = random.Random(seed)
    return lambda t: tuple(rng.uniform(-8.0, 8.0) for _ in range(3))   # GX1 range: 300 deg/s
