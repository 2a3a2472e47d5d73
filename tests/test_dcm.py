"""The DCM engine against the bit-accurate model of :mod:`sim.attitude`, update for update, on
the Fig. 7-like motion with a bias, quantised like the GX1: the long runs in Verilator on the
emitted Verilog, their first updates in pysim too, which must agree in every matrix word, angle
and cycle count."""

import numpy as np
import pytest
from amaranth.sim import Simulator

from components import rejection
from gyrostab.verilated import VerilatedModel
from hdl.dcm_seq import DCMEngine, AttitudeCore
from hdl.formats import FloatFormat, FixedFormat
from sim import attitude


RATE_WIDTH, RATE_FRAC = 21, 16          # the sensor interface's rates: counts x 17, 2**-16
DT_WIDTH, TIME_SCALE = 18, 10           # its dt: ticks x 3, 2**-10 (Table 2, 10 bits)
GAIN = 8500 / 32_768_000                # GX1 protocol: rad/s per count


def sensor_samples(start, n, b, bias=(0.012, -0.021, 0.004), seed=0):
    """Sensor-interface rates and dt: ``2**b`` samples at rest (bias only), then ``n`` samples
    of the motion from ``start`` seconds, with bias and a little noise, in counts x 17."""
    rng = np.random.default_rng(seed)
    f = float(attitude.DEFAULT_SAMPLE_RATE)
    t = start + np.arange(n) / f
    motion = attitude.fig7_motion().body_rates(t)
    true = np.concatenate([np.zeros((1 << b, 3)), motion]) + np.asarray(bias)
    noisy = true + rng.normal(0, 0.002, true.shape)
    counts = np.clip(np.round(noisy / GAIN), -32768, 32767).astype(np.int64)
    return counts * 17, np.full(len(counts), 3, np.int64)     # one 3 ms tick: 3 x 2**-10 s


def model_run(fmt, b, rates, dt, angle, renormalize=0):
    _, corrected = attitude.correct(rates, b)
    dt = dt[1 << b:]
    rf = attitude.corrected_format(RATE_WIDTH, RATE_FRAC, b)
    df = attitude.dt_format(DT_WIDTH, TIME_SCALE)
    theta = attitude.increments(fmt, rf, df, corrected, dt)
    c = attitude.propagate(fmt, theta, renormalize_every=renormalize)
    return corrected, dt, c, attitude.euler(fmt, angle, c)


def run_engine(dut, corrected, dt):
    """Feed the updates in pysim; return per update the matrix, the angles, the cycles it
    took and the overflow flag."""
    out = []

    async def testbench(ctx):
        ctx.set(dut.o.ready, 1)
        for rates, d in zip(corrected, dt):
            ctx.set(dut.i.valid, 1)
            ctx.set(dut.i.payload.rates, [int(r) for r in rates])
            ctx.set(dut.i.payload.dt, int(d))
            await ctx.tick().until(dut.i.ready)
            ctx.set(dut.i.valid, 0)
            cycles = 1
            while not ctx.get(dut.o.valid):
                await ctx.tick()
                cycles += 1
            angles = [ctx.get(dut.o.payload.roll), ctx.get(dut.o.payload.pitch),
                      ctx.get(dut.o.payload.yaw)]
            await ctx.tick()
            matrix = (dut.matrix if dut.architecture == "paper" else dut.register_file)
            out.append(([ctx.get(matrix[k]) for k in range(9)], angles, cycles,
                        ctx.get(dut.overflow)))

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(testbench)
    sim.run()
    return out


def run_engine_verilated(dut, corrected, dt):
    """:func:`run_engine` on the emitted Verilog in Verilator, the same handshakes on the same
    cycles (the minimal architecture's matrix read from its register file)."""
    paper = dut.architecture == "paper"
    model = VerilatedModel(dut, probes=() if paper else ("rf",))
    angles, matrix = dut.o.payload.shape(), dut.matrix.shape() if paper else None
    sample = dut.i.payload.shape()
    model.set(dut.o.ready, 1)
    out = []
    for rates, d in zip(corrected, dt):
        model.set(dut.i.valid, 1)
        model.set(dut.i.payload, sample.const({"rates": [int(r) for r in rates],
                                               "dt": int(d)}).as_bits())
        model.run(1 << 62, sampled=[(dut.i.ready, 1)])     # tick().until(i.ready)
        model.set(dut.i.valid, 0)
        taken = model.cycle
        if not model.get(dut.o.valid):
            model.run(1 << 62, equal=[(dut.o.valid, 1)])
        cycles = 1 + model.cycle - taken
        o = angles.from_bits(model.get(dut.o.payload))
        model.run(model.cycle + 1)
        words = (list(matrix.from_bits(model.get(dut.matrix))) if paper
                 else [model.get(("rf", k)) for k in range(9)])
        out.append((words, [o.roll, o.pitch, o.yaw], cycles, model.get(dut.overflow)))
    return out


ENGINES = [
    ("paper", FloatFormat(6, 18), 1000, 0),
    ("paper", FloatFormat(6, 12, "truncate"), 1000, 0),
    ("paper", FloatFormat(6, 18), 1000, 7),
    ("minimal", FloatFormat(6, 18), 1000, 0),
    ("minimal", FloatFormat(5, 10, "truncate"), 150, 0),
    ("minimal", FloatFormat(6, 18), 200, 7),
]


def engine_case(architecture, fmt, n, renormalize):
    """The model's run and the engine for one case: ``(dut, corrected, dt, c, angles)``."""
    b, angle = 9, FixedFormat(2, 14)
    rates, dt = sensor_samples(22.0, n, b)
    corrected, dt, c, angles = model_run(fmt, b, rates, dt, angle, renormalize)
    dut = DCMEngine(fmt, architecture, angle=angle, renormalize=renormalize,
                    rate_fixed=attitude.corrected_format(RATE_WIDTH, RATE_FRAC, b),
                    dt_fixed=attitude.dt_format(DT_WIDTH, TIME_SCALE))
    return dut, corrected, dt, c, angles


@pytest.mark.parametrize("architecture, fmt, n, renormalize", ENGINES, ids=lambda v: str(v))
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


@pytest.mark.parametrize("architecture, fmt, n, renormalize", ENGINES, ids=lambda v: str(v))
def test_engine_matches_the_model(architecture, fmt, n, renormalize, verilator):
    dut, corrected, dt, c, angles = engine_case(architecture, fmt, n, renormalize)
    out = run_engine_verilated(dut, corrected, dt)
    assert len(out) == n
    for k, (matrix, got_angles, _, overflow) in enumerate(out):
        assert matrix == [int(w) for w in c[k]], f"matrix differs after update {k}"
        assert got_angles == [int(a) for a in angles[k]], f"angles differ after update {k}"
        assert not overflow
    renormalized = [bool(renormalize) and (k + 1) % renormalize == 0 for k in range(n)]
    plain = [o[2] for o, r in zip(out, renormalized) if not r]
    extra = [o[2] - dut.latency for o, r in zip(out, renormalized) if r]
    if architecture == "paper":
        assert set(plain) == {dut.latency} and dut.latency <= 100   # the bound
        assert set(extra) <= {dut.renormalization_latency}
    else:
        assert max(plain) <= dut.latency            # data-dependent, within the bounds
        assert max(extra, default=0) <= dut.renormalization_latency
    assert len(extra) == n // renormalize if renormalize else not extra
    print(f"\n[{architecture} DCM, {fmt.describe()}] cycles per update: min {min(plain)}, "
          f"mean {sum(plain) / len(plain):.0f}, max {max(plain)} (bound {dut.latency})"
          + (f"; a renormalisation adds up to {max(extra)} (bound "
             f"{dut.renormalization_latency})" if extra else ""))


def test_engine_parameters():
    rf, df = attitude.corrected_format(21, 16, 9), attitude.dt_format(18, 10)
    assert rejection(lambda: DCMEngine(architecture="fast", rate_fixed=rf, dt_fixed=df)) == (
        ValueError, "architecture must be one of 'paper', 'minimal', not 'fast'")
    assert rejection(lambda: DCMEngine(architecture="minimal", renormalize=-1, rate_fixed=rf,
                                       dt_fixed=df)) == (
        ValueError, "renormalize must be an integer between 0 and 65536, not -1")
    # dt shares the rates' converter: with a 4-bit exponent (smallest normal 2**-6) a 3 ms
    # tick of 2**-10 s cannot be a normal number.
    assert rejection(lambda: DCMEngine(FloatFormat(4, 12), rate_fixed=rf, dt_fixed=df)) == (
        ValueError, "dt_fixed Q9.10 cannot share the converter of rate_fixed Q6.25 in "
                    "float(e4, m12, nearest_even): dt must fit below the rates' sign bit and "
                    "every dt be a normal number")


@pytest.mark.parametrize("architecture, n, spacing", [("paper", 300, 100), ("minimal", 60, 1700)])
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
            ctx.set(dut.rates, [int(x) for x in r])
            ctx.set(dut.dt, int(d))
            ctx.set(dut.new, 1)
            await ctx.tick()
            ctx.set(dut.new, 0)
            for _ in range(spacing):
                _, _, valid, roll, pitch, yaw = await ctx.tick().sample(
                    dut.o.valid, dut.o.payload.roll, dut.o.payload.pitch, dut.o.payload.yaw)
                if valid:
                    got.append([roll, pitch, yaw])
        assert ctx.get(dut.dropped) == 0 and ctx.get(dut.overflow) == 0

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(testbench)
    sim.run()
    assert got == want.tolist()
    assert status[:1 << b] == [(0, (1 << b) - k) for k in range(1 << b)]
    assert status[(1 << b) + 1:] == [(1, 0)] * (n - 1)
