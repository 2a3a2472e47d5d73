"""Benchmarks: throughput of the bit-accurate float model and of the gateware in pysim.

Figures are printed, not asserted; on the shared 2-core machine compare ratios from one run.
"""

import time

import numpy as np

from hdl.fpmath import FloatFormat, FloatAdd, FloatMul
from sim import fpmodel


def _rate(fn, n):
    fn()                                # warm-up (numpy allocations, imports)
    start = time.perf_counter()
    fn()
    return n / (time.perf_counter() - start)


def bench_model(n=1_000_000, fmt=FloatFormat(), seed=0):
    """Operations per second of :func:`sim.fpmodel.add` and :func:`~sim.fpmodel.mul`."""
    rng = np.random.default_rng(seed)
    a = rng.integers(0, 1 << fmt.width, n, dtype=np.uint64)
    b = rng.integers(0, 1 << fmt.width, n, dtype=np.uint64)
    return {
        "add_per_s": _rate(lambda: fpmodel.add(fmt, a, b), n),
        "mul_per_s": _rate(lambda: fpmodel.mul(fmt, a, b), n),
    }


def bench_pysim(n=2000, fmt=FloatFormat(), seed=0):
    """Simulated clock cycles per second of the float units in Amaranth's pysim."""
    from amaranth.sim import Simulator
    rng = np.random.default_rng(seed)
    results = {}
    for name, dut in (("float_mul", FloatMul(fmt)),
                      ("float_add_parallel", FloatAdd(fmt, "parallel")),
                      ("float_add_iterative", FloatAdd(fmt, "iterative"))):
        operands = rng.integers(0, 1 << (2 * fmt.width), n).tolist()
        cycles = 0

        async def testbench(ctx, dut=dut, operands=operands):
            nonlocal cycles
            ctx.set(dut.o.ready, 1)
            ctx.set(dut.i.valid, 1)
            for word in operands:
                ctx.set(dut.i.payload.as_value(), word)
                await ctx.tick().until(dut.i.ready)
                cycles += 1
            while ctx.get(dut.o.valid) == 0:
                await ctx.tick()

        sim = Simulator(dut)
        sim.add_clock(1e-6)
        sim.add_testbench(testbench)
        start = time.perf_counter()
        sim.run()
        elapsed = time.perf_counter() - start
        results[name] = {"operations": n, "operations_per_s": n / elapsed}
    return results


def main(args):
    model = bench_model(args.model_ops)
    print(f"model  add: {model['add_per_s'] / 1e6:6.2f} M op/s   "
          f"mul: {model['mul_per_s'] / 1e6:6.2f} M op/s   (goal >= 1 M op/s each)")
    for name, r in bench_pysim(args.pysim_ops).items():
        print(f"pysim  {name:20s} {r['operations_per_s']:9.0f} op/s")
