"""Stream test helpers shared by every gateware test: drive a sink, collect a source.

A stream unit is run with :func:`run_stream` on a list of packed input payloads; it returns
a :class:`Run`: the packed output payloads in order, for each its latency (the clock edges from
the input transfer to the first cycle its result was valid), and the cycles the whole run
took. Random gaps on the input and back-pressure on the output exercise the handshake; VCDs
are written (one per named run) into the folder named by ``GYROSTAB_VCD`` when it is set.
:func:`run_stream_verilated` is the same run without gaps on the unit's emitted Verilog in
Verilator, for long ones.
"""

import random
from typing import NamedTuple

from amaranth.lib import data

from sim.pysim import simulate

from gyrostab.verilated import VerilatedModel


def _raw(payload):
    """The plain value under a payload (a ``lib.data`` view or a signal)."""
    return payload.as_value() if isinstance(payload, data.View) else payload


class Run(NamedTuple):
    outputs: list
    latencies: list
    cycles: int             # cycles up to and including the last output transfer


def run_stream(dut, inputs, *, sink="i", source="o", valid_prob=1.0, ready_prob=1.0,
               seed=0, vcd_name=None, max_cycles=None):
    """Simulate ``dut`` on packed ``inputs``; return a :class:`Run`."""
    i, o = getattr(dut, sink), getattr(dut, source)
    i_payload, o_payload = _raw(i.payload), _raw(o.payload)
    mask = (1 << len(o_payload)) - 1
    rng = random.Random(seed)
    outputs, latencies = [], []
    in_cycles = []
    cycles = [0]
    limit = max_cycles if max_cycles is not None else 200 * (len(inputs) + 10)

    async def testbench(ctx):
        index = 0
        offered = False                 # a stream source keeps valid up until the transfer
        waiting_since = None            # first cycle the pending output was valid
        driven = {}                     # set a signal only when its value changes

        def drive(signal, value):
            if driven.get(id(signal)) != value:
                ctx.set(signal, value)
                driven[id(signal)] = value

        for cycle in range(limit):
            if len(outputs) == len(inputs):
                return
            offer = index < len(inputs) and (offered or rng.random() < valid_prob)
            drive(i.valid, offer)
            if offer:
                drive(i_payload, inputs[index])
            drive(o.ready, ready_prob >= 1 or rng.random() < ready_prob)
            _, _, i_valid, i_ready, o_valid, o_ready, payload = await ctx.tick().sample(
                i.valid, i.ready, o.valid, o.ready, o_payload)
            offered = offer and not i_ready
            if i_valid and i_ready:
                in_cycles.append(cycle)
                index += 1
            if o_valid and waiting_since is None:
                waiting_since = cycle
            if o_valid and o_ready:
                outputs.append(payload & mask)
                latencies.append(waiting_since - in_cycles[len(outputs) - 1])
                waiting_since = None
                cycles[0] = cycle + 1
        raise AssertionError(f"{len(outputs)} of {len(inputs)} results after {limit} cycles")

    simulate(dut, testbench, vcd_name=vcd_name)
    return Run(outputs, latencies, cycles[0])


def run_stream_verilated(dut, inputs, *, sink="i", source="o", max_cycles=None):
    """:func:`run_stream` without gaps or back-pressure (``valid_prob`` and ``ready_prob``
    1) on the emitted Verilog of ``dut`` in Verilator: the same :class:`Run`."""
    i, o = getattr(dut, sink), getattr(dut, source)
    limit = max_cycles if max_cycles is not None else 200 * (len(inputs) + 10)
    model = VerilatedModel(dut)
    model.set(o.ready, 1)
    taken, given = model.record(i), model.record(o)
    model.feed(i, inputs)
    while len(given) < len(inputs) and model.cycle < limit:
        model.run(min(limit, model.cycle + 10 * len(inputs) + 100))
    if len(given) < len(inputs):
        raise AssertionError(f"{len(given)} of {len(inputs)} results after {limit} cycles")
    given = given[:len(inputs)]
    # Always ready: a result is taken at the first edge it is valid.
    return Run([payload for _, payload in given],
               [out - into for (out, _), (into, _) in zip(given, taken)], given[-1][0] + 1)
