"""The control law and mixer against the bit-accurate model (sim/control.py), update for
update: the motors and the saturation flag for several gain sets, with inputs from gentle to
saturating, in Verilator on the emitted Verilog, with pysim on the first updates (the same
results at the same latency); and the gain form's checks."""

from fractions import Fraction

import numpy as np
import pytest
from sim.pysim import simulate, transact
from streams import run_stream, run_stream_verilated

from components import elaborated, rejection
from hdl.control import ControlLaw
from sim.control import ControlModel
from hdl.params import ControlGains, Gain, StickMapping, stick_mapping, to_gain, stick_scale
from kit import STICKS, random_inputs


GAIN_SETS = {
    # A lead with its zero below its pole, and modest rate and yaw gains.
    "lead": ControlGains(lead_gain=Gain(57, -4), lead_zero=Gain(51, -9),
                         lead_pole=Gain(55, -11), rate=Gain(45, -3), yaw=Gain(33, -2)),
    # Large gains: the law saturates and the mixer limits often.
    "hot": ControlGains(lead_gain=Gain(63, 2), lead_zero=Gain(60, 2), lead_pole=Gain(63, -6),
                        rate=Gain(40, 1), yaw=Gain(63, 1)),
    # Terms switched off, among them the pole's leak (an integrator: the state saturates).
    "sparse": ControlGains(lead_gain=Gain(1, 0), lead_zero=Gain(5, -3), lead_pole=Gain(0, 0),
                           rate=Gain(0, 0), yaw=Gain(3, -1)),
}

def run_law(dut, inputs):
    """The law in pysim, one transaction an update: ``(motors, saturated)`` and the cycles
    from each offer to its result."""
    out, cycles = [], []

    async def testbench(ctx):
        for d in inputs:
            p, n = await transact(ctx, dut.i, dut.o, d)
            out.append(([int(p.motors[k]) for k in range(4)], int(p.saturated)))
            cycles.append(n)

    simulate(dut, testbench)
    return out, cycles


def run_law_streamed(run, dut, inputs):
    """The law fed back to back by ``run`` (:func:`run_stream` in pysim or
    :func:`run_stream_verilated`): ``(motors, saturated)`` and the cycles from each input's
    transfer to its result."""
    layout, result = dut.i.payload.shape(), dut.o.payload.shape()
    streamed = run(dut, [layout.const(d).as_bits() for d in inputs],
                   max_cycles=(dut.latency + 10) * (len(inputs) + 1))
    out = []
    for bits in streamed.outputs:
        p = result.from_bits(bits)
        out.append(([int(p.motors[k]) for k in range(4)], int(p.saturated)))
    return out, streamed.latencies


def law_inputs(rng, span, n=(100, 100, 60, 40)):
    """Inputs from gentle to saturating: ``n`` updates of each kind."""
    return (random_inputs(rng, n[0], span, 0.001, (0.4, 0.6))
            + random_inputs(rng, n[1], span, 0.02) + random_inputs(rng, n[2], span, 0.3)
            + random_inputs(rng, n[3], span, 2.0))


def check_law(model, inputs, got):
    """Every update's motors and saturation flag are the model's; returns the saturated
    updates."""
    assert len(got) == len(inputs)
    saturations = 0
    for k, (d, (motors, saturated)) in enumerate(zip(inputs, got)):
        want_motors, _, want_sat = model.step(**d)
        assert (motors, saturated) == (want_motors, want_sat), f"update {k}: {d}"
        saturations += want_sat
    return saturations


@pytest.mark.parametrize("gains", GAIN_SETS, ids=str)
@pytest.mark.parametrize("span", [50_000, 1000], ids=["50MHz", "1MHz"])
def test_law_matches_the_model(gains, span, verilator):
    """300 updates of each gain set in Verilator, at one latency (pysim's, below)."""
    inputs = law_inputs(np.random.default_rng(len(gains) + span), span)
    dut = ControlLaw(GAIN_SETS[gains], STICKS[span], span)
    model = ControlModel(GAIN_SETS[gains], STICKS[span], span)
    got, latencies = run_law_streamed(run_stream_verilated, dut, inputs)
    saturations = check_law(model, inputs, got)
    assert len(set(latencies)) == 1
    # The inputs reach the limits (and, but for the hot gains, stay inside them too).
    assert 0 < saturations and (gains == "hot" or saturations < len(inputs))
    print(f"\n[control law, {gains}, span {span}] latency {dut.latency} cycles, "
          f"{saturations} of {len(inputs)} updates saturated")


@pytest.mark.parametrize("gains", ["hot", "sparse"])
def test_law_in_pysim_is_the_verilog(gains, verilator):
    """40 updates from gentle to saturating: in pysim, one at a time, the model's results
    at the law's latency; fed back to back, the same results at the same latencies in pysim
    and in the Verilog."""
    span = 50_000
    inputs = law_inputs(np.random.default_rng(7), span, (10, 10, 10, 10))
    dut = lambda: ControlLaw(GAIN_SETS[gains], STICKS[span], span)
    law = dut()
    got, cycles = run_law(law, inputs)
    model = ControlModel(GAIN_SETS[gains], STICKS[span], span)
    assert check_law(model, inputs, got) > 0
    assert set(cycles) == {law.latency}
    streamed = run_law_streamed(run_stream, dut(), inputs)
    assert streamed == run_law_streamed(run_stream_verilated, dut(), inputs)
    assert streamed[0] == got


def test_latency_is_well_inside_the_frame():
    dut = elaborated(ControlLaw(GAIN_SETS["lead"], STICKS[50_000]))
    # One to see the input; 9 loads of 4 cycles (fetch, select, limit, write), 42 products
    # of 4 (fetch, read, multiply, accumulate) and 18 results written; 3 ms at 50 MHz is
    # 150 000 cycles.
    assert dut.latency == 1 + 9 * 4 + 42 * 4 + 18 and dut.latency < 150_000 // 500


def test_stick_mapping_of_the_drift_budget():
    m = STICKS[50_000]
    assert (m.centre, m.half, m.low) == (75_000, 25_000, 50_000)
    # Full deflection commands the drift budget's scale to within alpha's resolution.
    s = stick_scale(300)
    assert abs(m.scale_degrees - s) <= s / 64
    assert 12 <= m.scale_degrees <= 13
    model = ControlModel(GAIN_SETS["lead"], m, 50_000)
    full = model.commands([m.centre + m.half, m.centre - m.half, m.low + 50_000, m.centre])
    assert full[0] == -full[1] == round(float(m.angle.value) * m.half)
    assert full[2:] == (0, 50_000)
    # Beyond full deflection the command stays at full deflection's.
    assert model.commands([2115 * 50, 885 * 50, 2115 * 50, 885 * 50])[:3] == (
        full[0], full[1], -round(float(m.yaw.value) * m.half))


def test_to_gain_is_nearest_with_a_small_alpha():
    for value in [Fraction(1, 3), 0.9, 447.7, 2.5e-4, 1, 63, 64, 65, 127.9]:
        g = to_gain(value)
        assert 32 <= g.alpha <= 63
        assert abs(g.value - Fraction(value)) <= Fraction(value) / 64
        # The neighbours on either side are no nearer.
        for alpha, beta in [(g.alpha - 1, g.beta), (g.alpha + 1, g.beta)]:
            if 1 <= alpha <= 63:
                assert abs(alpha * Fraction(2) ** beta - Fraction(value)) >= \
                       abs(g.value - Fraction(value))
    assert to_gain(0) == Gain(0, 0)


def test_gain_and_law_reject():
    assert rejection(lambda: Gain(64, 0)) == (
        ValueError, "alpha must be an integer between 0 and 63, not 64")
    assert rejection(lambda: Gain(3, 0.5)) == (TypeError, "beta must be an integer, not 0.5")
    g = GAIN_SETS["lead"]
    assert rejection(lambda: ControlGains(g.lead_gain, g.lead_zero, 0.5, g.rate, g.yaw)) == (
        TypeError, "lead_pole must be a Gain, not 0.5")
    wide = ControlGains(lead_gain=Gain(63, 4), lead_zero=Gain(1, 0), lead_pole=Gain(1, -8),
                        rate=Gain(1, 0), yaw=Gain(1, 0))
    sticks = STICKS[50_000]
    assert rejection(lambda: ControlLaw(wide, sticks)) == (
        ValueError, "gain lead_gain = 63 x 2**4 overflows the multiplier: with the shift 8 of "
                    "the smallest gain it needs 18 bits, more than 17")
    assert rejection(lambda: ControlLaw(g, sticks, span=1 << 17)) == (
        ValueError, "span must be an integer between 1 and 131071, not 131072")
    assert rejection(lambda: ControlLaw(g, None)) == (
        TypeError, "sticks must be a StickMapping, not None")
    assert rejection(lambda: stick_mapping(50_000_000, 150)) == (
        ValueError, "angle gain 55/32 x 25000 cycles reaches 32768 LSB: the command leaves "
                    "its format")
    assert rejection(lambda: stick_mapping(50_000_000, -3)) == (
        ValueError, "scale_degrees must be a positive number, not -3")
    assert rejection(lambda: StickMapping(75_000, 80_000, 50_000, Gain(1, 0), Gain(1, 0))) == (
        ValueError, "half must be an integer between 1 and 75000, not 80000")
    assert rejection(lambda: to_gain(-1)) == (ValueError, "value must not be negative, not -1.0")
