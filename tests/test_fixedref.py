"""The fixed-point reference blocks of Table 3 against exact integer arithmetic."""

import numpy as np
import pytest

from hdl.fixedref import FixedAdd, FixedMul
from components import rejection
from streams import run_stream


@pytest.mark.parametrize("cls, op", [(FixedAdd, lambda a, b: a + b),
                                     (FixedMul, lambda a, b: a * b)])
def test_matches_integers(cls, op):
    width = 25
    dut = cls(width)
    lo, hi = -(1 << (width - 1)), (1 << (width - 1)) - 1
    rng = np.random.default_rng(25)
    a = [lo, lo, hi, hi, 0, -1] + rng.integers(lo, hi, 2000, endpoint=True).tolist()
    b = [lo, hi, lo, hi, -1, -1] + rng.integers(lo, hi, 2000, endpoint=True).tolist()
    mask = (1 << width) - 1
    run = run_stream(dut, [(x & mask) | (y & mask) << width for x, y in zip(a, b)])
    out_width = len(dut.o.payload)
    want = [op(x, y) & ((1 << out_width) - 1) for x, y in zip(a, b)]
    assert run.outputs == want
    assert set(run.latencies) == {dut.latency} == {1}
    assert out_width == {FixedAdd: width + 1, FixedMul: 2 * width}[cls]


def test_width_is_checked():
    assert rejection(lambda: FixedAdd(1)) == (
        ValueError, "width must be an integer between 2 and 62, not 1")
    assert rejection(lambda: FixedMul(25.0)) == (TypeError, "width must be an integer, not 25.0")
