"""The DCM engine against the bit-accurate model of :mod:`sim.attitude`, update for update, on
the Fig. 7-like motion with a bias, quantised like the GX1: the long runs in Verilator on the
emitted Verilog, their first updates in pysim too, which must agree in every matrix word, angle
and cycle count."""

from functools import cache

import numpy as np
import pytest

from components import rejection, elaborated
from sim.pysim import simulate
from hdl.dcm_seq import PaperDCMEngine, MinimalDCMEngine, ENGINES, dcm_engine, AttitudeCore
from hdl.params import ARCHITECTURES, AidingGains, DEFAULT_AIDING_GAINS, Gain
from hdl.formats import FloatFormat, FixedFormat
from kit import (sensor_samples, accel_samples, model_run, run_engine, run_engine_verilated,
                 RATE_WIDTH, RATE_FRAC, DT_WIDTH, TIME_SCALE, WINDUP)
from sim import attitude, fastcore, fpmodel

B, ANGLE = 9, FixedFormat(2, 14)
#: The engines' rate and dt formats (the sensor interface's, with B bias bits).
ENGINE_FORMATS = (attitude.corrected_format(RATE_WIDTH, RATE_FRAC, B),
                  attitude.dt_format(DT_WIDTH, TIME_SCALE))
RUNS = [
    ("paper", FloatFormat(6, 18), 1000, 0),
    ("paper", FloatFormat(6, 12, "truncate"), 1000, 0),
    ("paper", FloatFormat(6, 18), 1000, 7),
    ("minimal", FloatFormat(6, 18), 1000, 0),
    ("minimal", FloatFormat(5, 10, "truncate"), 150, 0),
    ("minimal", FloatFormat(6, 18), 200, 7),
]

@cache
def model_case(fmt, n, renormalize):
    """The model's run of one case, ``(corrected, dt, c, angles)``, once per test process
    (both architectures and both tests below read it; nothing writes to it)."""
    rates, dt = sensor_samples(22.0, n, B)
    return model_run(fmt, B, rates, dt, ANGLE, renormalize)


def engine_case(architecture, fmt, n, renormalize):
    """The model's run and the engine for one case: ``(dut, corrected, dt, c, angles)``."""
    dut = dcm_engine(fmt, architecture, angle=ANGLE, renormalize=renormalize,
                     rate_fixed=attitude.corrected_format(RATE_WIDTH, RATE_FRAC, B),
                     dt_fixed=attitude.dt_format(DT_WIDTH, TIME_SCALE))
    return (dut, *model_case(fmt, n, renormalize))

@pytest.mark.parametrize("architecture, fmt, n, renormalize", RUNS, ids=lambda v: str(v))
def test_engine_begins_as_in_pysim(architecture, fmt, n, renormalize, verilator):
    """The first updates of each run below (past its first renormalisation, where it has
    them) in pysim and in Verilator: the same matrix, angles, cycles and overflow flag after
    each."""
    prefix = 15 if architecture == "paper" else 8
    runs = []
    for run in (run_engine, run_engine_verilated):
        dut, corrected, dt, _, _ = engine_case(architecture, fmt, n, renormalize)
        runs.append(run(dut, corrected[:prefix], dt[:prefix]))
    assert runs[0] == runs[1]

@pytest.mark.parametrize("architecture, fmt, n, renormalize", RUNS, ids=lambda v: str(v))
def test_engine_matches_the_model(architecture, fmt, n, renormalize, verilator):
    dut, corrected, dt, c, angles = engine_case(architecture, fmt, n, renormalize)
    out = run_engine_verilated(dut, corrected, dt)
    assert len(out) == n
    for k, (matrix, got_angles, _, overflow, saturated) in enumerate(out):
        assert matrix == [int(w) for w in c[k]], f"matrix differs after update {k}"
        assert got_angles == [int(a) for a in angles[k]], f"angles differ after update {k}"
        assert not overflow and not saturated
    renormalized = [bool(renormalize) and (k + 1) % renormalize == 0 for k in range(n)]
    plain = [o[2] for o, r in zip(out, renormalized) if not r]
    latency, renormalization = dut.latency.cycles, dut.renormalization_latency.cycles
    extra = [o[2] - latency for o, r in zip(out, renormalized) if r]
    # The paper's schedule is fixed; the minimal engine's bit-serial units depend on the data.
    assert dut.latency.exact == (architecture == "paper")
    assert dut.renormalization_latency.exact == (architecture == "paper" or not renormalize)
    if dut.latency.exact:
        assert set(plain) == {latency} and latency <= 200       # the paper DCM's cycle budget
        assert set(extra) <= {renormalization}
    else:
        assert max(plain) <= latency                # data-dependent, within the bounds
        assert max(extra, default=0) <= renormalization
    assert len(extra) == n // renormalize if renormalize else not extra
    print(f"\n[{architecture} DCM, {fmt.describe()}] cycles per update: min {min(plain)}, "
          f"mean {sum(plain) / len(plain):.0f}, max {max(plain)} (latency {dut.latency})"
          + (f"; an update with a renormalisation takes up to {max(extra) + latency} "
             f"(latency {dut.latency} + {dut.renormalization_latency})" if extra else ""))

# Turns about one axis by these angles (rad) per update, rate x dt with powers of two, so
# that a product by 0, 1 or theta is exact. theta = 1 turns the axis's 2 x 2 block of C like
# (1 + i)**n: its Euler angle (yaw C21 about z, pitch -C31 about y) is 2 after the 2nd
# update, out of Q2.14, and 0 again after the 4th (the block is -4 I). Three turns of 1024
# bring the block to about 2**32, and the steps of 1 then take a sum past the largest word
# (about 2**33) while every product stays exact: about z the first sum of an element's dot
# product overflows, about y the second. The last update overflows nothing.
FLAG_THETAS = (1, 1, 1, 1, 1024, 1024, 1024, 1, 1, 0)


@cache
def flag_case(axis):
    """``(corrected, dt, matrices, overflow, saturated)`` of :data:`FLAG_THETAS` about
    ``axis``, the flags per update the model's."""
    fmt, rf, df = FloatFormat(6, 18), *ENGINE_FORMATS
    corrected = np.zeros((len(FLAG_THETAS), 3), np.int64)
    dt = np.zeros(len(FLAG_THETAS), np.int64)
    for k, theta in enumerate(FLAG_THETAS):
        seconds = 64 if theta >= 64 else 1
        corrected[k, axis] = (theta // seconds) << rf.frac_bits
        dt[k] = seconds << df.frac_bits
    c, _, overflow, saturated = fastcore.run_core(fmt, rf, df, ANGLE, corrected, dt)
    # The compiled twin's matrices and angle flags are the golden model's.
    assert np.array_equal(c, attitude.propagate(fmt, attitude.increments(fmt, rf, df,
                                                                         corrected, dt)))
    _, want = fpmodel.to_fixed(fmt, ANGLE, np.stack(
        [c[:, 7], c[:, 6] ^ np.uint64(1 << (fmt.width - 1)), c[:, 3]], -1), flags=True)
    assert np.array_equal(saturated, want.any(-1))
    return corrected, dt, c, overflow.tolist(), saturated.tolist()


# The minimal engine flags every unit's overflow in one place: one axis of it.
FLAG_RUNS = [(a, axis, s) for a in ARCHITECTURES for axis in (2, 1)
             for s in ("pysim", "verilator") if (a, axis) != ("minimal", 1)]


@pytest.mark.parametrize("architecture, axis, simulator", FLAG_RUNS,
                         ids=[f"{a}-{'xyz'[axis]}-{s}" for a, axis, s in FLAG_RUNS])
def test_flags_rise_with_the_models(architecture, axis, simulator, request):
    """The angles' saturated flag is the model's, update by update; overflow rises on the
    update where the model's first overflows (a sum, every product exact), and stays."""
    corrected, dt, c, overflow, saturated = flag_case(axis)
    # What the case is for: saturated rises and falls before any overflow, and the last
    # update overflows nothing by itself.
    assert saturated[:5] == [0, 1, 1, 0, 1] and overflow.index(1) == 8 and not overflow[-1]
    if simulator == "verilator":
        request.getfixturevalue("verilator")
    run = run_engine if simulator == "pysim" else run_engine_verilated
    dut = dcm_engine(FloatFormat(6, 18), architecture, angle=ANGLE,
                     rate_fixed=ENGINE_FORMATS[0], dt_fixed=ENGINE_FORMATS[1])
    out = run(dut, corrected, dt)
    assert [o[0] for o in out] == c.tolist()
    got = [o[4] for o in out]
    assert got == saturated, f"saturated per update {got}, the model's {saturated}"
    got, want = [o[3] for o in out], [int(any(overflow[:k + 1])) for k in range(len(out))]
    assert got == want, f"overflow after each update {got}, the model's {want}"


def test_engine_parameters():
    rf, df = attitude.corrected_format(21, 16, 9), attitude.dt_format(18, 10)
    assert rejection(lambda: dcm_engine(architecture="fast", rate_fixed=rf, dt_fixed=df)) == (
        ValueError, "architecture must be one of 'paper', 'minimal', not 'fast'")
    assert rejection(lambda: MinimalDCMEngine(renormalize=-1, rate_fixed=rf, dt_fixed=df)) == (
        ValueError, "renormalize must be an integer between 0 and 65536, not -1")
    # dt shares the rates' converter: with a 4-bit exponent (smallest normal 2**-6) a 3 ms
    # tick of 2**-10 s cannot be a normal number.
    assert rejection(lambda: PaperDCMEngine(FloatFormat(4, 12), rate_fixed=rf, dt_fixed=df)) == (
        ValueError, "dt_fixed Q9.10 cannot share the converter of rate_fixed Q6.25 in "
                    "float(e4, m12, nearest_even): dt must fit below the rates' sign bit and "
                    "every dt be a normal number")

def test_engines_share_a_signature():
    rf, df = attitude.corrected_format(21, 16, 9), attitude.dt_format(18, 10)
    paper, minimal = (elaborated(dcm_engine(FloatFormat(), a, rate_fixed=rf, dt_fixed=df))
                      for a in ARCHITECTURES)
    assert (type(paper), type(minimal)) == (PaperDCMEngine, MinimalDCMEngine)
    assert tuple(ENGINES) == ARCHITECTURES          # an engine for every Config choice
    # The paper's engine shows its matrix registers besides; the minimal one keeps the matrix
    # in its register file, which only it has.
    assert {**minimal.signature.members, "matrix": paper.signature.members["matrix"]} \
        == dict(paper.signature.members)
    assert hasattr(minimal, "register_file") and not hasattr(paper, "register_file")
    # Take, convert (4 + 4), the increments (1 + 4), nine elements of an issue, the
    # products (4) and two sums (6 each), the angles (3 + 4), show: within the 200 cycles
    # of the budget. The minimal engine's bound within its 3000.
    assert str(paper.latency) == str(1 + 8 + 5 + 9 * (1 + 4 + 12) + 7 + 1) == "175"
    assert str(minimal.latency).startswith("<= ") and minimal.latency.cycles <= 3000

# A strobe every 200 cycles for the paper's engine: the bound on its update.
@pytest.mark.parametrize("architecture, n, spacing", [("paper", 150, 200), ("minimal", 30, 1700)])
def test_core_from_the_sensor_interface(architecture, n, spacing):
    """Bias summer and engine together, fed as the GX1 sensor interface feeds them (a strobe
    every ``spacing`` cycles): the angles are the model's, from the first sample after the
    initialisation on."""
    b, fmt, angle = 4, FloatFormat(6, 18), FixedFormat(2, 14)
    rates, dt = sensor_samples(3.0, n, b, seed=1)
    _, _, _, want = model_run(fmt, b, rates, dt, angle)
    dut = AttitudeCore(fmt, architecture, b=b, angle=angle)
    got, status = [], []

    async def testbench(ctx):
        ctx.set(dut.o.ready, 1)
        for r, d in zip(rates, dt):
            status.append((ctx.get(dut.init_done), ctx.get(dut.remaining)))
            ctx.set(dut.i.payload, {"rates": [int(x) for x in r], "dt": int(d)})
            ctx.set(dut.i.valid, 1)
            await ctx.tick()
            ctx.set(dut.i.valid, 0)
            await ctx.tick().repeat(spacing)
        assert ctx.get(dut.dropped) == 0 and ctx.get(dut.overflow) == 0

    async def angles(ctx):
        # Always ready: every result is valid for one cycle (two in a row would count once).
        while True:
            await ctx.posedge(dut.o.valid)
            got.append([ctx.get(dut.o.payload[axis]) for axis in ("roll", "pitch", "yaw")])

    simulate(dut, testbench, background=[angles])
    assert got == want.tolist()
    assert status[:1 << b] == [(0, (1 << b) - k) for k in range(1 << b)]
    assert status[(1 << b) + 1:] == [(1, 0)] * (n - 1)


# Accelerometer aiding: the gates active (white linear accelerations of 1 g, about 0.18 g
# through the accelerometer filter, so that the weight takes 0 and values between 0 and 1)
# and inactive (no gates: the weight is always 1), and with a renormalisation every 7
# updates; the gains raised (kp 0.5/s, ki 0.25/s**2) so that a thousand updates move the
# matrix well away from the gyro-only one.
LOUD = AidingGains(kp=Gain(1, -1), ki=Gain(1, -2), gate=DEFAULT_AIDING_GAINS.gate,
                   innovation=DEFAULT_AIDING_GAINS.innovation)
NO_GATE = AidingGains(kp=LOUD.kp, ki=LOUD.ki, gate=Gain(0, 0))
# Each case's model run (some 4 s for 1000 aided updates) is made once: the tests that read
# it share a pytest-xdist worker (their group), and aided_case's cache.
AIDED_RUNS = [pytest.param(*run, id="-".join(map(str, run)), marks=pytest.mark.xdist_group(
    f"aided-{run[1]}-{run[2]}")) for run in [
    ("paper", "gated", 1000, 0),
    ("paper", "ungated", 1000, 0),
    ("paper", "windup", 300, 7),
    ("minimal", "gated", 1000, 0),
    ("minimal", "ungated", 1000, 0),
    ("minimal", "windup", 150, 7),
]]
# "windup": the integral wound up to its limit (kit.WINDUP), the matrix renormalised.
AIDED_GAINS = {"gated": (LOUD, 1.0), "ungated": (NO_GATE, 0.05), "windup": (WINDUP, 1.0)}


@cache
def aided_case(gate, n, renormalize):
    """The aided model's run of one case: ``(corrected, dt, accel, c, angles, w)``."""
    fmt, (rf, df) = FloatFormat(6, 18), ENGINE_FORMATS
    gains, jolt = AIDED_GAINS[gate]
    rates, dt = sensor_samples(22.0, n, B)
    _, corrected = attitude.correct(rates, B)
    dt = dt[1 << B:]
    accel = accel_samples(22.0, n, jolt, seed=5)
    c, _, integral, w = attitude.propagate_aided(fmt, rf, df, corrected, dt, accel,
                                                 gains=gains, renormalize_every=renormalize)
    return (corrected, dt, accel, c, attitude.euler(fmt, ANGLE, c), fpmodel.decode(fmt, w),
            attitude.integral_limited(fmt, integral))


def aided_engine(architecture, gate, renormalize):
    return dcm_engine(FloatFormat(6, 18), architecture, angle=ANGLE, renormalize=renormalize,
                      rate_fixed=ENGINE_FORMATS[0], dt_fixed=ENGINE_FORMATS[1],
                      aiding="accel", aiding_gains=AIDED_GAINS[gate][0])


@pytest.mark.parametrize("architecture, gate, n, renormalize", AIDED_RUNS)
def test_aided_engine_begins_as_in_pysim(architecture, gate, n, renormalize, verilator):
    corrected, dt, accel, c, *_ = aided_case(gate, n, renormalize)
    prefix = 12 if architecture == "paper" else 6
    waits, dut = [], aided_engine(architecture, gate, renormalize)
    runs = [run_engine(dut, corrected[:prefix],
                       dt[:prefix], accel[:prefix], waits=waits),
            run_engine_verilated(aided_engine(architecture, gate, renormalize),
                                 corrected[:prefix], dt[:prefix], accel[:prefix])]
    assert runs[0] == runs[1]
    assert [o[0] for o in runs[0]] == c[:prefix].tolist()
    # After each update's angles, the correction for the next, in its latency (the paper's
    # exactly).
    assert waits[0] == 0
    if dut.aiding_latency.exact:
        assert set(waits[1:]) == {dut.aiding_latency.cycles}
    else:
        assert max(waits[1:]) <= dut.aiding_latency.cycles


@pytest.mark.parametrize("architecture, gate, n, renormalize", AIDED_RUNS)
def test_aided_engine_matches_the_model(architecture, gate, n, renormalize, verilator):
    corrected, dt, accel, c, angles, w, at_limit = aided_case(gate, n, renormalize)
    # What the case is for: the gate at 0, between and at 1, or always 1; the integral at its
    # limit (for a while) or never; and an aided run apart from the gyro-only one.
    if gate == "gated":
        assert (w == 0).any() and ((w > 0) & (w < 1)).any()
        # The innovation gate acts: without it, the first updates already differ.
        fmt, (rf, df) = FloatFormat(6, 18), ENGINE_FORMATS
        acceleration_gate_only = attitude.propagate_aided(
            fmt, rf, df, corrected[:100], dt[:100], accel[:100],
            gains=AidingGains(kp=LOUD.kp, ki=LOUD.ki, gate=LOUD.gate))[0]
        assert (acceleration_gate_only != c[:100]).any()
    else:
        assert (w == 1).all()
    assert (at_limit.any() and not at_limit.all()) if gate == "windup" else not at_limit.any()
    theta = attitude.increments(FloatFormat(6, 18), *ENGINE_FORMATS, corrected, dt)
    plain = attitude.propagate(FloatFormat(6, 18), theta, renormalize_every=renormalize)
    assert (plain[-1] != c[-1]).sum() >= 6
    dut = aided_engine(architecture, gate, renormalize)
    limited = []
    out = run_engine_verilated(dut, corrected, dt, accel, limited)
    assert len(out) == n
    # Sticky, from the correction that first held the integral at its limit (the correction
    # follows its update's angles, so the flag shows at the next update's).
    assert limited == np.logical_or.accumulate(np.r_[False, at_limit[:-1]]).tolist()
    for k, (matrix, got_angles, _, overflow, saturated) in enumerate(out):
        assert matrix == c[k].tolist(), f"matrix differs after update {k}"
        assert got_angles == angles[k].tolist(), f"angles differ after update {k}"
        assert not overflow and not saturated
    # From taking a data set to its angles (the correction follows them).
    cycles = [o[2] for o in out]
    renorm = dut.renormalization_latency.cycles
    if dut.latency.exact:
        assert set(cycles) <= {dut.latency.cycles, dut.latency.cycles + renorm}
        assert dut.latency.cycles <= 200                    # the paper DCM's cycle budget
    else:
        assert max(cycles) <= dut.latency.cycles + renorm
    print(f"\n[{architecture} DCM, aided, {gate}] cycles from a data set to its angles: "
          f"min {min(cycles)}, max {max(cycles)} (latency {dut.latency}); then the "
          f"correction, {dut.aiding_latency}")
