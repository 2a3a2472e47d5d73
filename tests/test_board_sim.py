"""The board-level simulation: the ISE project's own Verilog (BoardTop on the board's pins,
with the reset synchroniser and the I/O buffers) in Icarus Verilog, with behavioural models
of the three Xilinx primitives it instantiates, replaying the cross-simulation's stimulus on
the board's pins. The ESC pins and TX equal the system's pysim trace, two cycles later (the
reset synchroniser's two stages); the LEDs show the status bits the board file assigns them;
and the seven-segment display, decoded with a font written here, shows the roll angle."""

import math
import subprocess

import pytest

from boards.spartan3_starter import BoardTop, Spartan3StarterPlatform
from gyrostab import crosssim
from gyrostab.verilated import value_at
from kit import recorded             # the same pysim run, in the same worker


SCENARIO = crosssim.SCENARIO
RESET_STAGES = 2          # the platform's reset synchroniser (two FDPE)

PRIMITIVES = """\
// Behavioural models of the Spartan-3 primitives in the ISE project's Verilog (unisims are
// not available here): IBUF, OBUFT and FDPE, as Xilinx's libraries guide defines them.
module IBUF(input I, output O); assign O = I; endmodule
module OBUFT(input I, input T, output O); assign O = T ? 1'bz : I; endmodule
module FDPE #(parameter INIT = 1'b1) (input C, input CE, input D, input PRE, output reg Q);
  initial Q = INIT;
  always @(posedge C or posedge PRE) if (PRE) Q <= 1'b1; else if (CE) Q <= D;
endmodule
"""

DECLARATIONS = """\
  reg rx = 1;
  reg [4:0] receiver = 0;
  wire tx, dp;
  wire [7:0] led;
  wire [3:0] esc, anodes;
  wire [6:0] segments;"""

INSTANCE = """\
  gyrostab dut(.clk50_0__io(clk), .reset_0__io(1'b0), .uart_0__rx__io(rx),
               .uart_0__tx__io(tx), .receiver_0__io(receiver), .esc_0__io(esc),
               .led_0__io(led), .switch_0__io(8'd{switches}),
               .display_7seg_0__segments__io(segments), .display_7seg_0__dp__io(dp),
               .display_7seg_0__anodes__io(anodes));"""

# Segments a-g (bit 0 = a) of the digits, from the usual seven-segment font.
FONT = {"0": "abcdef", "1": "bc", "2": "abdeg", "3": "abcdg", "4": "bcfg", "5": "acdfg",
        "6": "acdefg", "7": "abc", "8": "abcdefg", "9": "abcdfg", "-": "g", " ": ""}
DECODE = {sum(1 << "abcdefg".index(s) for s in segs): ch for ch, segs in FONT.items()}


def run_board(tmp_path, switches):
    stimulus, trace = recorded("paper")
    config = SCENARIO.config("paper")
    plan = Spartan3StarterPlatform().build(BoardTop(config), name="gyrostab",
                                           do_build=False)
    (tmp_path / "gyrostab.v").write_text(plan.files["gyrostab.v"])
    (tmp_path / "primitives.v").write_text(PRIMITIVES)
    cycles = stimulus.cycles + RESET_STAGES
    (tmp_path / "tb.v").write_text(crosssim.icarus_testbench(
        DECLARATIONS, INSTANCE.format(switches=switches),
        "anodes, dp, segments, led, esc, tx", 26, cycles))
    # The stimulus, RESET_STAGES cycles later: the system starts when the reset is released.
    crosssim.write_events([(c + RESET_STAGES if c else 0, rx, pins)
                           for c, rx, pins in stimulus.events], str(tmp_path))
    subprocess.run(["iverilog", "-g2005", "-o", "sim", "tb.v", "primitives.v", "gyrostab.v"],
                   cwd=tmp_path, check=True, capture_output=True)
    subprocess.run(["vvp", "-n", "sim"], cwd=tmp_path, check=True, capture_output=True)
    changes = crosssim.read_trace(tmp_path / "trace.txt")
    return trace, changes


def fields(value):
    return {"tx": value & 1, "esc": value >> 1 & 0xf, "led": value >> 5 & 0xff,
            "segments": value >> 13 & 0x7f, "dp": value >> 20 & 1,
            "anodes": value >> 21 & 0xf}


@pytest.mark.xdist_group("crosssim-paper")
def test_board_pins_show_the_system(icarus, tmp_path):
    trace, changes = run_board(tmp_path, switches=0b01)       # SW1-SW0 = 01: roll
    led_names = ("sensor_ok", "initialising", "armed", "failsafe", "receiver_ok", "overflow",
                 "saturated")
    # Both sides hold their levels between their changes: every cycle where either changes.
    cycles = sorted({c - RESET_STAGES for c, _ in changes} | {c for c, *_ in trace.changes})
    for cycle in (c for c in cycles if 0 <= c < trace.cycles):
        pins = fields(value_at(changes, cycle + RESET_STAGES))
        _, esc, tx, status, _ = trace.change_at(cycle)
        assert pins["tx"] == tx and pins["esc"] == esc, (
            f"ESC or TX pins differ from the system's at cycle {cycle}")
        status = trace.decode_status(status)
        want = sum(status[name] << bit for bit, name in enumerate(led_names))
        assert pins["led"] == want, f"LEDs {pins['led']:08b} != {want:08b} at cycle {cycle}"

    # The display: the last complete scan, AN3 (the leftmost digit) to AN0; the pins are
    # active low (PinsN).
    shown, point = {}, None
    end = trace.cycles + RESET_STAGES
    for value in (value_at(changes, c)
                  for c in range(end - 4 * SCENARIO.config().clk_freq // 1000, end)):
        pins = fields(value)
        lit = [d for d in range(4) if not pins["anodes"] >> d & 1]
        if len(lit) == 1:
            shown[lit[0]] = DECODE[~pins["segments"] & 0x7f]
            if not pins["dp"]:
                point = lit[0]
    assert sorted(shown) == [0, 1, 2, 3] and point == 1       # "-12.3": the point on AN1
    text = "".join(shown[d] for d in (3, 2, 1, 0))
    degrees = float(text[:3].replace(" ", "") + "." + text[3])
    # The value latched within the last 0.1 s (ten conversions a second), to a tenth.
    recent = [180 / math.pi * trace.decode_status(s)["roll"] / 2 ** 14
              for c, _, _, s, _ in trace.changes
              if c > trace.cycles - 0.12 * SCENARIO.config().clk_freq]
    recent.append(180 / math.pi * trace.status()["roll"] / 2 ** 14)
    assert any(abs(degrees - r) <= 0.06 for r in recent), (text, recent)
    assert degrees > 1
