"""Cross-simulation of the whole system: one recorded stimulus through pysim (the Amaranth
design), Icarus Verilog and Verilator (the emitted Verilog, which is what a user synthesises),
and the three output traces, which must be identical cycle for cycle.

The stimulus is what arrives on the system's input pins: the GX1's serial line (``rx``) and the
receiver's five pulse lines. It is recorded in a pysim run with the sensor emulator on the
serial pins (:func:`record`): the emulator answers the gateware's continuous-mode command, so
its line depends on the gateware, but it is a fixed list of edges once recorded, and the
Verilog simulators replay that list. The trace is what leaves on the output pins, the ESC
lines, ``tx``, the status word and the telemetry pin, written whenever any of them changes.

Timing, the same in all three simulators: cycle ``k``'s rising edge comes half a cycle after
time ``k`` (in cycles); an input event of cycle ``c`` is applied at time ``c``, so that edge
``c`` is the first to see it; and the outputs of cycle ``k`` are sampled after edge ``k`` and
before the next input event.
"""

import bisect
import os
import shutil
import subprocess
import time
from dataclasses import dataclass
from fractions import Fraction

from amaranth.sim import Simulator

from sim.pysim import Timestamped
from .verilated import VerilatedModel, merge, pysim_tracer
from .verilog import convert
from hdl.top import Gyrostab, status_layout
from hdl.params import AIDED_RENORMALIZE, Config, RECEIVER_CHANNELS
from sim.gx1 import GX1Emulator, FaultInjector


__all__ = ["Stimulus", "PulseReader", "Trace", "receiver_edges", "record", "replay_pysim",
           "run_icarus", "run_verilator", "SimulatorMissing", "SIMULATORS", "require", "Scenario",
           "SCENARIO", "cross_simulate", "play", "write_events", "icarus_testbench",
           "read_trace"]


#: The receiver's frame: every channel's pulse starts together every 20 ms (50 Hz R/C frame).
FRAME = Fraction(1, 50)

#: The Verilog simulators and the executables each needs.
SIMULATORS = {"icarus": ("iverilog", "vvp"), "verilator": ("verilator", "g++")}


class SimulatorMissing(RuntimeError):
    """A simulator the cross-simulation needs is not on PATH."""


def require(simulator):
    """Raise :class:`SimulatorMissing`, naming the tools, unless ``simulator``'s are on PATH."""
    missing = [tool for tool in SIMULATORS[simulator] if shutil.which(tool) is None]
    if missing:
        raise SimulatorMissing(f"{simulator} needs {', '.join(missing)} on PATH (the README's "
                               f"one non-pip dependency)")


@dataclass
class Stimulus:
    """The input pins over ``cycles`` cycles: ``events`` lists ``(cycle, rx, receiver)``, the
    levels from that cycle on, in increasing cycle order, the first at cycle 0."""
    cycles: int
    events: list

    def __post_init__(self):
        if not self.events or self.events[0][0] != 0:
            raise ValueError(f"events must start at cycle 0, not {self.events[:1]!r}")
        cycles = [e[0] for e in self.events]
        if any(b <= a for a, b in zip(cycles, cycles[1:])) or cycles[-1] >= self.cycles:
            raise ValueError(f"event cycles must increase and stay below cycles "
                             f"{self.cycles}")

    @classmethod
    def merge(cls, cycles, rx_edges, receiver_edges):
        """One event list from the serial line's ``(cycle, level)`` edges and the
        receiver's ``(cycle, pins)`` edges (each starting at cycle 0)."""
        changes = {}
        for c, level in rx_edges:
            changes.setdefault(c, {})["rx"] = level
        for c, pins in receiver_edges:
            changes.setdefault(c, {})["receiver"] = pins
        events, rx, pins = [], 1, 0
        for c in sorted(changes):
            if c >= cycles:
                break
            rx = changes[c].get("rx", rx)
            pins = changes[c].get("receiver", pins)
            events.append((c, rx, pins))
        return cls(cycles, events)


class PulseReader:
    """Complete high pulses on ``channels`` pins, from their levels sampled at increasing
    cycles (every cycle, or only where they change); a pulse still high at the end is not
    complete."""
    def __init__(self, channels):
        self._rise = [None] * channels

    def sample(self, cycle, bits, tag=None):
        """The pins' levels ``bits`` (bit k: pin k) from ``cycle`` on; returns the pulses that
        ended at ``cycle``, as ``(pin, first cycle high, cycles high, tag)``, with the ``tag``
        given as the pulse rose."""
        ended = []
        for k, rise in enumerate(self._rise):
            high = bits >> k & 1
            if high and rise is None:
                self._rise[k] = cycle, tag
            elif not high and rise is not None:
                ended.append((k, rise[0], cycle - rise[0], rise[1]))
                self._rise[k] = None
        return ended


@dataclass
class Trace:
    """The output pins: ``changes`` lists ``(cycle, esc, tx, status, telemetry)`` (``status``
    as the integer of :func:`hdl.top.status_layout`, ``telemetry`` the MAVLink downlink's pin)
    at cycle 0 and at every cycle where one of them differs from the cycle before;
    ``aiding``, the system's (the aided status has one field more)."""
    cycles: int
    changes: list
    aiding: str = "none"

    @classmethod
    def from_model(cls, model, dut, cycles):
        """Run ``model`` (a :class:`gyrostab.verilated.VerilatedModel` of the system
        ``dut``) to cycle ``cycles``; its trace."""
        logs = [model.trace(port) for port in (dut.esc, dut.tx, dut.status, dut.telemetry)]
        model.run(cycles)
        return cls(cycles, merge(*logs), dut.config.aiding)

    def esc_pulses(self):
        """Each ESC output's complete pulses, as ``(first cycle high, cycles high)``."""
        pulses, reader = [[] for _ in range(4)], PulseReader(4)
        for cycle, esc, *_ in self.changes:
            for k, start, width, _ in reader.sample(cycle, esc):
                pulses[k].append((start, width))
        return pulses

    def telemetry_edges(self):
        """The telemetry pin's ``(cycle, level)`` changes, from cycle 0."""
        edges = [(0, 1)]
        for cycle, *_, level in self.changes:
            if level != edges[-1][1]:
                edges.append((cycle, level))
        return edges

    def change_at(self, cycle):
        """The entry of ``changes`` in force at ``cycle``."""
        return self.changes[bisect.bisect_right(self.changes, cycle,
                                                key=lambda change: change[0]) - 1]

    def status(self, cycle=None):
        """The status at ``cycle`` (the last one by default), as a dict of its fields."""
        return self.decode_status(self.change_at(self.cycles - 1 if cycle is None else cycle)[3])

    def decode_status(self, value):
        """A status integer as a dict of its fields."""
        fields, layout = {}, status_layout(aiding=self.aiding)
        for name, member in layout:
            raw = value >> member.offset & ((1 << member.width) - 1)
            shape = member.shape
            if getattr(shape, "signed", False) and raw >> (member.width - 1):
                raw -= 1 << member.width
            fields[name] = raw
        return fields


def receiver_edges(clk_freq, sticks, cycles):
    """The receiver pins' edges for ``sticks(t)``: the five pulse widths in seconds
    (:data:`hdl.top.RECEIVER_CHANNELS` order) of the frame starting at ``t``, or ``None`` for
    a frame without pulses (the receiver lost). ``(cycle, pins)``, from cycle 0."""
    frame = round(FRAME * clk_freq)
    edges, level = [(0, 0)], 0
    for start in range(0, cycles, frame):
        widths = sticks(start / clk_freq)
        if widths is None:
            continue
        widths = [round(w * clk_freq) for w in widths]
        if len(widths) != len(RECEIVER_CHANNELS) or not all(0 < w < frame for w in widths):
            raise ValueError(f"sticks({start / clk_freq:g}) must be "
                             f"{len(RECEIVER_CHANNELS)} widths within a frame, not {widths!r}")
        level = (1 << len(widths)) - 1
        edges.append((start, level))
        for width in sorted(set(widths)):
            level &= ~sum(1 << k for k, w in enumerate(widths) if w == width)
            edges.append((start + width, level))
    if edges[1:] and edges[1][0] == 0:
        edges.pop(0)
    return edges


def _split(value, size):
    return value & 0xf, value >> 4 & 1, value >> 5 & ((1 << size) - 1), value >> 5 + size


def _pysim(dut, cycles, drive):
    """Run ``dut`` for ``cycles``, the inputs driven by the processes ``drive(sim)`` adds;
    return the output trace (logged as the outputs change, not sampled every cycle)."""
    top = Timestamped(dut)
    sim = Simulator(top)
    sim.add_clock(1e-6)
    drive(sim)
    logs = pysim_tracer(sim, top, [dut.esc, dut.tx, dut.status, dut.telemetry])

    async def until_the_end(ctx):
        await ctx.delay(cycles * 1e-6)

    sim.add_testbench(until_the_end)
    sim.run()
    return Trace(cycles, [change for change in merge(*logs) if change[0] < cycles],
                 dut.config.aiding)


def play(pin, edges):
    """A pysim process setting ``pin`` to each ``(cycle, value)`` of ``edges`` at its time."""
    async def process(ctx):
        now = 0
        for cycle, value in edges:
            if cycle > now:
                await ctx.delay((cycle - now) * 1e-6)
                now = cycle
            ctx.set(pin, value)
    return process


def record(config, seconds, sticks, rate_source, faults=None, accel=(0, 0, 0)):
    """Simulate the system of ``config`` in pysim for ``seconds`` with the GX1 emulator on the
    serial pins (its rates from ``rate_source(t)``, its accelerometer words ``accel``,
    through the fault injector ``faults``) and the receiver pulses of ``sticks``
    (:func:`receiver_edges`). Returns the stimulus the pins saw, the output trace and the
    emulator (its log)."""
    if not isinstance(config, Config):
        raise TypeError(f"config must be a Config, not {config!r}")
    dut = Gyrostab(config)
    cycles = round(Fraction(seconds) * config.clk_freq)
    emulator = GX1Emulator(config.clk_freq, config.baud, rate_source=rate_source, accel=accel,
                           period=1 / Fraction(config.sample_rate),
                           tick_period=config.tick_period, faults=faults)
    emulator.stop_at(seconds)
    pins = receiver_edges(config.clk_freq, sticks, cycles)

    def drive(sim):
        emulator.add_to(sim, rx=dut.rx, tx=dut.tx)
        sim.add_process(play(dut.receiver, pins))

    trace = _pysim(dut, cycles, drive)
    rx = emulator.rx_edges if emulator.rx_edges and emulator.rx_edges[0][0] == 0 else \
        [(0, 1)] + emulator.rx_edges
    return Stimulus.merge(cycles, rx, pins), trace, emulator


def replay_pysim(config, stimulus):
    """The trace of the system of ``config`` in pysim, its pins driven by ``stimulus``."""
    dut = Gyrostab(config)

    def drive(sim):
        sim.add_process(play(dut.rx, [(c, rx) for c, rx, _ in stimulus.events]))
        sim.add_process(play(dut.receiver, [(c, pins) for c, _, pins in stimulus.events]))

    return _pysim(dut, stimulus.cycles, drive)


def _replay_timed(config, stimulus, workdir):
    start = time.perf_counter()
    trace = replay_pysim(config, stimulus)
    return trace, 0.0, time.perf_counter() - start


def _write_verilog(config, workdir):
    os.makedirs(workdir, exist_ok=True)
    path = os.path.join(workdir, "gyrostab.v")
    with open(path, "w") as f:
        f.write(convert(Gyrostab(config), name="gyrostab"))
    return path


def write_events(events, workdir):
    """``events`` (``(cycle, rx, receiver)``) as ``events.txt`` for the Verilog harnesses."""
    with open(os.path.join(workdir, "events.txt"), "w") as f:
        f.writelines(f"{c} {rx} {pins}\n" for c, rx, pins in events)


def icarus_testbench(declarations, instance, outputs, width, cycles):
    """An Icarus testbench that replays ``events.txt`` (``cycle rx receiver`` per line: the
    pins ``rx`` and ``receiver`` it declares) and writes ``trace.txt``: ``cycle value`` in
    hex of the concatenation ``outputs`` (``width`` bits) at cycle 0 and whenever it
    changes, for ``cycles`` cycles. Rising edges at 10k + 5 ns, input events at 10c ns,
    outputs sampled 2 ns after an edge (the module docstring's timing)."""
    return f"""`timescale 1ns/1ps
module tb;
  reg clk = 0;
{declarations}
{instance}
  always #5 clk = ~clk;
  integer fd, ev, cycle, at, level, pins;
  reg [{width}-1:0] now, last;
  initial begin
    ev = $fopen("events.txt", "r");
    while ($fscanf(ev, "%d %d %d\\n", at, level, pins) == 3) begin
      #(at * 10 - $time);
      rx = level;
      receiver = pins;
    end
  end
  initial begin
    fd = $fopen("trace.txt", "w");
    for (cycle = 0; cycle < {cycles}; cycle = cycle + 1) begin
      @(posedge clk);
      #2;
      now = {{{outputs}}};
      if (cycle == 0 || now !== last) $fwrite(fd, "%0d %h\\n", cycle, now);
      last = now;
    end
    $fclose(fd);
    $finish;
  end
endmodule
"""


def read_trace(path):
    """``[(cycle, value)]`` from an :func:`icarus_testbench` trace."""
    with open(path) as f:
        return [(int(cycle), int(value, 16)) for cycle, value in
                (line.split() for line in f)]


def _widths(config):
    return len(RECEIVER_CHANNELS), status_layout(aiding=config.aiding).size


def run_icarus(config, stimulus, workdir):
    """The trace of the emitted Verilog in Icarus Verilog (``-g2005``). Returns ``(trace,
    seconds to compile, seconds to run)``."""
    require("icarus")
    rw, sw = _widths(config)
    source = _write_verilog(config, workdir)
    write_events(stimulus.events, workdir)
    declarations = (f"  reg rst = 0, rx = 1;\n  reg [{rw}-1:0] receiver = 0;\n  wire tx;\n"
                    f"  wire [3:0] esc;\n  wire [{sw}-1:0] status;\n  wire telemetry;")
    instance = ("  gyrostab dut(.clk(clk), .rst(rst), .rx(rx), .tx(tx), .receiver(receiver),"
                " .esc(esc), .status(status), .telemetry(telemetry));")
    with open(os.path.join(workdir, "tb.v"), "w") as f:
        f.write(icarus_testbench(declarations, instance, "telemetry, status, tx, esc", sw + 6,
                                 stimulus.cycles))
    start = time.perf_counter()
    _run(["iverilog", "-g2005", "-o", "sim", "tb.v", os.path.basename(source)], workdir)
    compiled = time.perf_counter()
    _run(["vvp", "-n", "sim"], workdir)
    ran = time.perf_counter()
    changes = [(c, *_split(v, sw)) for c, v in read_trace(os.path.join(workdir, "trace.txt"))]
    return Trace(stimulus.cycles, changes, config.aiding), compiled - start, ran - compiled


def run_verilator(config, stimulus, workdir=None):
    """The trace of the emitted Verilog in Verilator (:class:`gyrostab.verilated.
    VerilatedModel`, built in its cache; ``workdir`` is not used). Returns ``(trace,
    seconds to build, seconds to run)``."""
    require("verilator")
    start = time.perf_counter()
    dut = Gyrostab(config)
    model = VerilatedModel(dut, name="gyrostab")
    built = time.perf_counter()
    model.schedule(dut.rx, [(c, rx) for c, rx, _ in stimulus.events])
    model.schedule(dut.receiver, [(c, pins) for c, _, pins in stimulus.events])
    trace = Trace.from_model(model, dut, stimulus.cycles)
    return trace, built - start, time.perf_counter() - built


def _run(command, workdir):
    proc = subprocess.run(command, cwd=workdir, capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(f"{command[0]} failed ({proc.returncode}):\n"
                           f"{proc.stdout[-3000:]}{proc.stderr[-3000:]}")


@dataclass(frozen=True)
class Scenario:
    """A short flight for the cross-simulation, at a reduced clock (200 kHz, 9600 baud, 40
    data sets per second, 5 ms ticks, a 0.1 s initialisation, a 50 ms receiver timeout: every
    duration a whole number of cycles; the telemetry at 14400 baud, HEARTBEAT at 10 Hz,
    ATTITUDE at 5 Hz, SYS_STATUS, RC_CHANNELS and SERVO_OUTPUT_RAW at 2 Hz, so that its
    frames show each state within the run): still for the bias initialisation, then rolling
    right and pitching down; centred sticks, armed at 0.2 s, half throttle from 0.26 s, the
    receiver lost at ``loss``; one packet in five corrupted (bit flips, garbage, framing).
    With ``aiding="accel"`` the system is the aided one and the accelerometer words ``accel``
    say level while the gyros turn it."""
    seconds: float = 0.55
    loss: float = 0.42
    fault_probability: float = 0.2
    seed: int = 3
    aiding: str = "none"
    accel: tuple = (0, 0, 0)

    def config(self, architecture="paper"):
        return Config(aiding=self.aiding,
                      renormalize=0 if self.aiding == "none" else AIDED_RENORMALIZE,
                      clk_freq=200_000, baud=9600, sample_rate=40,
                      tick_period=Fraction(1, 200), init_period=Fraction(1, 10),
                      architecture=architecture, receiver_timeout=Fraction(1, 20),
                      telemetry_baud=14400, telemetry_heartbeat_rate=10,
                      telemetry_attitude_rate=5, telemetry_sys_status_rate=2,
                      telemetry_rc_rate=2, telemetry_servo_rate=2)

    @staticmethod
    def rates(t):
        return (0.5 if t > 0.16 else 0.0, -0.3 if t > 0.3 else 0.0, 0.0)

    def sticks(self, t):
        if t >= self.loss:
            return None
        return (1.5e-3, 1.5e-3, 1.5e-3 if t > 0.26 else 1.0e-3, 1.5e-3,
                2.0e-3 if t > 0.2 else 1.0e-3)

    def faults(self):
        return FaultInjector(self.fault_probability, ("flip", "garbage", "frame"),
                             seed=self.seed)

    def record(self, architecture="paper"):
        """The pysim run: ``(stimulus, trace, seconds)``."""
        start = time.perf_counter()
        stimulus, trace, _ = record(self.config(architecture), self.seconds, self.sticks,
                                    self.rates, faults=self.faults(), accel=self.accel)
        return stimulus, trace, time.perf_counter() - start


SCENARIO = Scenario()
#: The same flight on the aided system (paper architecture: the minimal engine's update and
#: correction take longer than the 25 ms between data sets at 200 kHz), the accelerometer
#: level: -1 g on z, 4681 counts (GX1 protocol: g = count x 7000 / 32 768 000).
AIDED_SCENARIO = Scenario(aiding="accel", accel=(0, 0, -4681))


def cross_simulate(architecture, workdir, scenario=SCENARIO, simulators=("icarus",
                                                                        "verilator")):
    """Run ``scenario`` in pysim (with the emulator) and replay its stimulus in each of
    ``simulators`` (of "pysim replay", "icarus", "verilator"). Returns ``{simulator:
    {"trace", "setup_s", "run_s", "cycles_per_s"}}``, the recording pysim run's first."""
    stimulus, trace, seconds = scenario.record(architecture)
    results = {"pysim": {"trace": trace, "setup_s": 0.0, "run_s": seconds}}
    runners = {"pysim replay": _replay_timed, "icarus": run_icarus,
               "verilator": run_verilator}
    for name in simulators:
        got, setup, run = runners[name](scenario.config(architecture), stimulus,
                                         os.path.join(workdir, architecture, name))
        results[name] = {"trace": got, "setup_s": setup, "run_s": run}
    for result in results.values():
        result["cycles_per_s"] = stimulus.cycles / result["run_s"]
    return results
