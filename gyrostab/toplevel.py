"""Backend 3 of the closed loop (:mod:`sim.flight`): the whole top level in pysim on its pins,
with the GX1 emulator on the serial lines, the pilot's pulses on the receiver and the vehicle
flown by the pulse widths on the ESC pins, and its check against backend 1.
"""

import time
from dataclasses import replace
from fractions import Fraction

from amaranth.hdl import Cat
from amaranth.sim import Simulator

from hdl.top import Gyrostab
from sim.flight import ModelController
from sim.gains import design
from sim.gx1 import GX1Emulator
from sim.quadrotor import Quadrotor, esc_command
from .crosssim import PulseReader, play, receiver_edges


__all__ = ["top_level_config", "fly_top_level", "check_top_level"]


def top_level_config(config, clk_freq=800_000):
    """``config`` at a reduced clock for backend 3, with the control gains designed for that
    clock's ESC span (:func:`sim.gains.design`): the same loop in 62 times fewer cycles.
    800 kHz is the slowest clock that makes 115 200 baud (7 cycles a bit, 0.8 % off) and
    every duration of the receiver (885 us) a whole number of cycles."""
    reduced = replace(config, clk_freq=clk_freq)
    return replace(reduced, gains=design(span=reduced.esc_span).gains)


def fly_top_level(flight, clk_freq=800_000):
    """Backend 3: the whole top level (:class:`hdl.top.Gyrostab`: UART, GX1 link, receiver
    capture, arming, the StabilisationCore, the ESC outputs) in pysim at ``clk_freq``, with
    the GX1 emulator on its serial pins (its rates the vehicle's, when it builds each
    packet), the pilot's pulses on the receiver pins, and the vehicle flown by the pulse
    widths it reads off the ESC pins (each width taking effect at its pulse's end).

    Returns a dict: ``pulses`` ``[(motor, first cycle high, cycles high, armed the cycle
    before)]``, ``datasets``
    (the link's rates and dt, in order), ``snapshots`` (the StabilisationCore's sticks and
    clear as it took each update), ``commands`` (``(cycle, motors)`` as each update's
    commands came out), ``true`` (the vehicle's attitude at each packet), ``cycles``,
    ``seconds``, ``config``. :func:`check_top_level` compares it with backend 1."""
    c = top_level_config(flight.config, clk_freq)
    dut = Gyrostab(c)
    stab, link = dut.stabilisation, dut.link
    cycles = round(flight.duration * clk_freq)
    vehicle = Quadrotor(step=flight.vehicle_step)
    vehicle.reset(motors=(0.0,) * 4, grounded=True)
    escs, events = [0.0] * 4, []        # the ESC commands, and their changes to come
    out = {"pulses": [], "datasets": [], "snapshots": [], "commands": [], "true": [],
           "cycles": cycles, "config": c}

    def advance_to(t):
        while events and events[0][0] <= t:
            when, motor, command = events.pop(0)
            vehicle.advance(escs, max(0.0, when - vehicle.t))
            escs[motor] = command
        vehicle.advance(escs, max(0.0, t - vehicle.t))

    def rates(t):
        advance_to(t)
        out["true"].append((t, vehicle.euler))
        return vehicle.rates

    def sticks(t):
        if any(a <= t < b for a, b in flight.losses):
            return None
        return flight.pilot.widths(t, 0.0, 0.0)

    emulator = GX1Emulator(clk_freq, c.baud, rate_source=rates,
                           period=1 / Fraction(c.sample_rate), tick_period=c.tick_period)
    emulator.stop_at(flight.duration)
    pins = receiver_edges(clk_freq, sticks, cycles)

    async def testbench(ctx):
        flags = Cat(dut.esc, link.new, stab.core.o.valid & stab.core.o.ready, stab.o.valid,
                    dut.status.armed)
        reader, f = PulseReader(4), 0
        for cycle in range(cycles):
            await ctx.tick()
            before, f = f, ctx.get(flags)
            if f >> 4 & 1:
                out["datasets"].append((tuple(ctx.get(link.rates[a]) for a in range(3)),
                                        ctx.get(link.dt)))
            if f >> 5 & 1:
                out["snapshots"].append((tuple(ctx.get(stab.sticks[a]) for a in range(4)),
                                         bool(ctx.get(stab.clear))))
            if f >> 6 & 1:
                payload = ctx.get(stab.o.payload)
                out["commands"].append((cycle, [int(m) for m in payload.motors]))
            for k, rise, width, armed in reader.sample(cycle, f & 0xf, bool(before >> 7 & 1)):
                out["pulses"].append((k, rise, width, armed))
                events.append((cycle / clk_freq, k, esc_command(width / clk_freq)))
        advance_to(cycles / clk_freq)

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    emulator.add_to(sim, rx=dut.rx, tx=dut.tx)
    sim.add_process(play(dut.receiver, pins))
    sim.add_testbench(testbench)
    start = time.perf_counter()
    sim.run()
    out["seconds"] = time.perf_counter() - start
    return out


def check_top_level(run):
    """Backend 3 against backend 1 on the same inputs: the model of the controller fed the
    data sets the link delivered, with the sticks and clear the StabilisationCore took,
    must give every command the gateware gave; and every ESC pulse must be 1 ms plus the
    last command before its period began if the system was armed as it began, else 1 ms
    (disarmed, failsafe). Returns the number of updates and of armed pulses checked;
    raises AssertionError on a difference."""
    c = run["config"]
    model = ModelController(c)
    snapshots, commands = iter(run["snapshots"]), iter(run["commands"])
    checked = []
    for k, (rates, dt) in enumerate(run["datasets"]):
        if not model.init_done:
            model.update(rates, dt, None, True)
            continue
        try:
            (sticks, clear), (cycle, gateware) = next(snapshots), next(commands)
        except StopIteration:
            break                       # the run ended before this update came out
        motors, _, _ = model.update(rates, dt, sticks, clear)
        assert motors == gateware, (f"update {k} (cycle {cycle}): model {motors}, gateware "
                                    f"{gateware}")
        checked.append((cycle, motors))
    low = c.esc_span                        # 1 ms is the span at this clock
    pulses = 0
    for motor, rise, width, armed in run["pulses"]:
        if not armed:                       # disarmed or failsafe: the 1 ms width
            assert width == low, f"motor {motor}'s pulse at cycle {rise}: {width} cycles"
            continue
        earlier = [m for cycle, m in checked if cycle < rise - 1]
        assert earlier and width == low + earlier[-1][motor], (
            f"motor {motor}'s pulse at cycle {rise}: {width} cycles, not 1 ms plus "
            f"{earlier[-1][motor] if earlier else None}")
        pulses += 1
    return len(checked), pulses
