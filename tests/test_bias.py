"""The bias summer in pysim against :func:`sim.attitude.correct` (exact integers)."""

import numpy as np
import pytest
from sim.pysim import simulate

from components import rejection
from hdl.bias import BiasSummer
from sim import attitude


def run_summer(dut, rates, dt, *, hold=()):
    """Strobe the samples in, 4 cycles apart; the output of a sample whose index is in
    ``hold`` is not taken until after the next strobe (so the next sample is dropped).
    Returns the outputs, the ``remaining`` seen with each sample, and the final ``init_done``
    and ``dropped``."""
    out, remaining, final = [], [], {}

    async def testbench(ctx):
        for k, (r, d) in enumerate(zip(rates, dt)):
            remaining.append((ctx.get(dut.remaining), ctx.get(dut.init_done)))
            ctx.set(dut.i.payload, {"rates": [int(x) for x in r], "dt": int(d)})
            ctx.set(dut.i.valid, 1)
            ctx.set(dut.o.ready, k not in hold and k - 1 not in hold)
            await ctx.tick()
            ctx.set(dut.i.valid, 0)
            for _ in range(3):
                ready = k not in hold
                ctx.set(dut.o.ready, ready)
                _, _, valid, payload = await ctx.tick().sample(dut.o.valid, dut.o.payload)
                if valid and ready:
                    out.append(([payload.rates[a] for a in range(3)], payload.dt))
        final.update(init_done=ctx.get(dut.init_done), dropped=ctx.get(dut.dropped))

    simulate(dut, testbench)
    return out, remaining, final


@pytest.mark.parametrize("b", [0, 1, 5])
def test_summer_matches_the_exact_model(b):
    rng = np.random.default_rng(b)
    n = (1 << b) + 40
    rates = rng.integers(-(1 << 20), 1 << 20, (n, 3))
    rates[:2] = [[-(1 << 20)] * 3, [(1 << 20) - 1] * 3]      # the extremes of 21 bits
    dt = rng.integers(0, 1 << 18, n)
    dut = BiasSummer(b, rate_width=21, dt_width=18)
    out, remaining, final = run_summer(dut, rates, dt)
    _, corrected = attitude.correct(rates, b)
    assert [o[0] for o in out] == corrected.tolist()
    assert [o[1] for o in out] == dt[1 << b:].tolist()
    # The countdown for the status display, then done.
    assert remaining == [((1 << b) - k, 0) for k in range(1 << b)] + [(0, 1)] * 40
    assert final == {"init_done": 1, "dropped": 0}


def test_summer_counts_a_sample_it_cannot_hand_on():
    rates = np.ones((8, 3), np.int64)
    dut = BiasSummer(1)
    out, _, final = run_summer(dut, rates, np.zeros(8, np.int64), hold={3})
    # Sample 3 is not taken before sample 4 arrives: 4 is dropped, 3 is delivered later.
    assert len(out) == 5 and final["dropped"] == 1


def test_summer_parameters():
    assert rejection(lambda: BiasSummer(33)) == (
        ValueError, "b must be an integer between 0 and 32, not 33")
