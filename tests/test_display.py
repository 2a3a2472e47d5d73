"""The status display at 10 kHz (1 ms = 10 cycles): the digits of hand-worked values on each
page, the overflow pattern, and the scan."""

import math

from sim.pysim import simulate

from components import rejection
from hdl.display import MINUS, SEGMENTS, Page, StatusDisplay, display_digits


CLK = 10_000
CHARS = {v: str(d) for d, v in enumerate(SEGMENTS)} | {MINUS: "-", 0: " "}


def render(digits, point):
    return "".join(CHARS[d] + ("." if k == point else "") for k, d in enumerate(digits))


CASES = [
    (Page.ANGLE, round(0.1 * 2**14), "  5.7"),          # 0.1 rad = 5.73 deg
    (Page.ANGLE, round(-0.5 * 2**14), "-28.6"),         # -28.65 deg
    (Page.ANGLE, round(math.radians(12.25) * 2**14), " 12.3"),
    (Page.ANGLE, 0, "  0.0"),
    (Page.ANGLE, round(math.radians(-99.9) * 2**14), "-99.9"),
    (Page.ANGLE, round(math.radians(100.4) * 2**14), "----"),   # beyond 99.9 deg
    (Page.COUNTDOWN, 32768, " 98.3"),                   # 2**15 samples at 333 Hz: 98.3 s
    (Page.COUNTDOWN, 1, "  0.0"),
    (Page.COUNT, 1234, "1234"),
    (Page.COUNT, 7, "   7"),
    (Page.COUNT, 0, "   0"),
    (Page.COUNT, 10000, "----"),
]


def test_reference_renders_the_hand_worked_values():
    for page, value, text in CASES:
        assert render(*display_digits(page, value)) == text, (page, value)


def test_display_shows_each_page():
    dut = StatusDisplay(CLK)
    shown, scans = [], []
    over = None

    async def testbench(ctx):
        for page, value, _ in CASES:
            ctx.set(dut.page, page)
            ctx.set(dut.value, value)
            await ctx.tick().repeat(2 * dut.refresh_cycles)
            shown.append(render([ctx.get(dut.digits[k]) for k in range(4)],
                                {4: None}.get(ctx.get(dut.point), ctx.get(dut.point))))
        # A value too wide for the input, flagged.
        ctx.set(dut.page, Page.COUNT)
        ctx.set(dut.value, 5)
        ctx.set(dut.over, 1)
        await ctx.tick().repeat(2 * dut.refresh_cycles)
        nonlocal over
        over = render([ctx.get(dut.digits[k]) for k in range(4)], None)
        # One scan of the last value: each anode in turn, 10 cycles each, with its digit.
        for _ in range(40):
            await ctx.tick()
            scans.append((ctx.get(dut.anodes), ctx.get(dut.segments)))

    simulate(dut, testbench)
    assert shown == [text for _, _, text in CASES]
    assert over == "----"
    assert sorted({a for a, _ in scans}) == [1, 2, 4, 8]
    assert all(seg == MINUS for _, seg in scans)       # the last case: ----
    assert [sum(1 for a, _ in scans if a == bit) for bit in (1, 2, 4, 8)] == [10] * 4


def test_rejects():
    assert rejection(lambda: StatusDisplay(12_345)) == (
        ValueError, "clk_freq must be a whole number of kHz, not 12345")
