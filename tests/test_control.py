"""The control law and mixer in pysim against the bit-accurate model (sim/control.py), update
for update: the motors, the saturation flag and the latency, for several gain sets,
with inputs from gentle to saturating; and the gain form's checks."""

from fractions import Fraction

import numpy as np
import pytest
from sim.pysim import simulate, transact

from components import rejection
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
    out = []

    async def testbench(ctx):
        for d in inputs:
            p, cycles = await transact(ctx, dut.i, dut.o, d)
            out.append(([int(p.motors[n]) for n in range(4)], int(p.saturated), cycles))

    simulate(dut, testbench)
    return out


@pytest.mark.parametrize("gains", GAIN_SETS, ids=str)
@pytest.mark.parametrize("span", [50_000, 1000], ids=["50MHz", "1MHz"])
def test_law_matches_the_model(gains, span):
    rng = np.random.default_rng(len(gains) + span)
    inputs = (random_inputs(rng, 100, span, 0.001, (0.4, 0.6))
              + random_inputs(rng, 100, span, 0.02) + random_inputs(rng, 60, span, 0.3)
              + random_inputs(rng, 40, span, 2.0))
    dut = ControlLaw(GAIN_SETS[gains], STICKS[span], span)
    model = ControlModel(GAIN_SETS[gains], STICKS[span], span)
    got = run_law(dut, inputs)
    saturations = 0
    for k, (d, (motors, saturated, cycles)) in enumerate(zip(inputs, got)):
        want_motors, _, want_sat = model.step(**d)
        assert (motors, saturated) == (want_motors, want_sat), f"update {k}: {d}"
        assert cycles == dut.latency
        saturations += want_sat
    # The inputs reach the limits (and, but for the hot gains, stay inside them too).
    assert 0 < saturations and (gains == "hot" or saturations < len(inputs))
    print(f"\n[control law, {gains}, span {span}] latency {dut.latency} cycles, "
          f"{saturations} of {len(inputs)} updates saturated")


def test_latency_is_well_inside_the_frame():
    dut = ControlLaw(GAIN_SETS["lead"], STICKS[50_000])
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
