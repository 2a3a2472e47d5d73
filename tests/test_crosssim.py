"""Cross-simulation of the whole system: one recorded stimulus (a GX1 stream with corrupted
packets, receiver pulses that arm the system and are then lost) through pysim, the emitted
Verilog in Icarus Verilog and in Verilator; the three output traces (ESC pins, TX, status)
must be identical cycle for cycle, for both DCM architectures. The pysim run is also checked
for what the stimulus is there to exercise, so that an empty trace cannot pass."""

import pytest

from gyrostab import crosssim
from hdl.arming import ArmState
from kit import recorded


SCENARIO = crosssim.SCENARIO
AIDED = crosssim.AIDED_SCENARIO
CLK = SCENARIO.config().clk_freq


ARCHITECTURES = [pytest.param(a, marks=pytest.mark.xdist_group(f"crosssim-{a}"))
                 for a in ("paper", "minimal")]
# The aided system beside the gyro-only one, whose run it is compared with.
CASES = [pytest.param(a, SCENARIO, id=a, marks=pytest.mark.xdist_group(f"crosssim-{a}"))
         for a in ("paper", "minimal")] + [
    pytest.param("paper", AIDED, id="paper-aided", marks=pytest.mark.xdist_group(
        "crosssim-paper"))]


@pytest.mark.parametrize("architecture", ARCHITECTURES)
def test_the_stimulus_exercises_the_system(architecture):
    stimulus, trace = recorded(architecture)
    armed = [c for c, *_ in trace.changes if trace.status(c)["state"] == ArmState.ARMED.value]
    assert armed, "never armed"
    end = trace.status()
    assert end["state"] == ArmState.FAILSAFE.value and end["cause"] == 0b10   # receiver
    assert end["checksum_errors"] > 0 and end["framing_errors"] > 0
    assert end["roll"] > 0 and end["pitch"] < 0
    ms = CLK // 1000
    pulses = trace.esc_pulses()
    widths = [[w for start, w in p if start < armed[0]] for p in pulses]
    assert all(w and set(w) == {ms} for w in widths)        # disarmed: 1.000 ms
    flying = [[w for start, w in p if armed[0] < start < SCENARIO.loss * CLK] for p in pulses]
    front, right, back, left = (f[-1] for f in flying)
    assert right > left                     # rolled right: the right motor pushes harder
    assert front > back                     # pitched down: the front motor pushes harder
    failsafe = [[w for start, w in p if start > (SCENARIO.loss + 0.06) * CLK] for p in pulses]
    assert all(w and set(w) == {ms} for w in failsafe)      # failsafe: 1.000 ms
    assert len(stimulus.events) > 1000
    # LD6 and LD5 are sticky: once the control law has saturated (the roll begins at zero
    # throttle) the flag stays set; no float operation overflowed.
    flags = [(trace.status(c)["saturated"], trace.status(c)["overflow"])
             for c, *_ in trace.changes]
    rise = [f for f, _ in flags].index(1)
    assert all(f for f, _ in flags[rise:]) and not any(o for _, o in flags)


@pytest.mark.xdist_group("crosssim-paper")
def test_the_aided_stimulus_exercises_the_aiding():
    """The same flight on the aided system, its accelerometer level: it ends nearer level
    in roll than the gyro-only run and no further in pitch (the accelerometer filter, rising
    from zero over 16 data sets, has had about ten of the run's), in failsafe as that one
    does, without overflow or the integral at its limit."""
    stimulus, trace = recorded("paper", AIDED)
    _, plain = recorded("paper")
    aided_end, plain_end = trace.status(), plain.status()
    assert 0 < aided_end["roll"] < plain_end["roll"]
    assert plain_end["pitch"] <= aided_end["pitch"] < 0
    assert aided_end["state"] == plain_end["state"] == ArmState.FAILSAFE.value
    # The aided status's one field more: the integral never reached its limit here.
    assert aided_end["limited"] == 0 and "limited" not in plain_end
    assert not any(trace.status(c)["overflow"] for c, *_ in trace.changes)
    assert len(stimulus.events) > 1000


@pytest.mark.parametrize("architecture, scenario", CASES)
def test_icarus_matches_pysim(architecture, scenario, icarus, tmp_path):
    stimulus, trace = recorded(architecture, scenario)
    got, _, _ = crosssim.run_icarus(scenario.config(architecture), stimulus, str(tmp_path))
    assert_same(got, trace)


# Verilator on the paper architecture only: its C++ build is the slowest step, and the
# minimal architecture's Verilog is cross-simulated in Icarus above.
@pytest.mark.parametrize("architecture, scenario", [CASES[0], CASES[2]])
def test_verilator_matches_pysim(architecture, scenario, verilator, tmp_path):
    stimulus, trace = recorded(architecture, scenario)
    got, _, _ = crosssim.run_verilator(scenario.config(architecture), stimulus, str(tmp_path))
    assert_same(got, trace)


def assert_same(got, want):
    assert got.cycles == want.cycles
    for g, w in zip(got.changes, want.changes):
        assert g == w, f"first difference at cycle {min(g[0], w[0])}: {g} != {w}"
    assert len(got.changes) == len(want.changes)


def test_stimulus_rejects():
    with pytest.raises(ValueError, match="events must start at cycle 0"):
        crosssim.Stimulus(10, [(1, 1, 0)])
    with pytest.raises(ValueError, match="event cycles must increase"):
        crosssim.Stimulus(10, [(0, 1, 0), (0, 0, 0)])
    with pytest.raises(ValueError, match=r"sticks\(0\) must be 5 widths within a frame"):
        crosssim.receiver_edges(CLK, lambda t: (1e-3,) * 4, 100)
