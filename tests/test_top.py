"""The whole system: both architectures convert, and the configuration's checks. The system
in pysim with the GX1 emulator and receiver pulses on its pins (bias initialisation, arming,
ESC widths that answer a rotation on the right motors, failsafe) is tests/test_crosssim.py's
stimulus test."""

import pytest

from components import rejection
from gyrostab.verilog import convert
from hdl.top import Gyrostab
from hdl.params import Config, RECEIVER_CHANNELS


@pytest.mark.parametrize("architecture", ["paper", "minimal"])
def test_both_architectures_convert(architecture):
    text = convert(Gyrostab(Config(architecture=architecture)), name="gyrostab")
    assert "module gyrostab(" in text and "esc" in text


def test_config_rejects():
    assert rejection(lambda: Config(baud=19200)) == (
        ValueError, "baud 19200 cannot carry 333.333 Hz: 23-byte packets need 76667 baud")
    assert rejection(lambda: Config(clk_freq=400_000)) == (
        ValueError, "clk_freq / baud must be at least 5 to sample reliably, not 400000 / "
                    "115200 = 3.47")
    assert rejection(lambda: Config(clk_freq=1_000_000)) == (
        ValueError, "baud 115200 is 3.55 % off with clk_freq 1e+06 (divisor 9); at most 2 % "
                    "is allowed")
    assert rejection(lambda: Config(architecture="fast")) == (
        ValueError, "architecture must be one of 'paper', 'minimal', not 'fast'")
    assert rejection(lambda: Gyrostab("default")) == (
        TypeError, "config must be a Config, not 'default'")
    assert RECEIVER_CHANNELS == ("roll", "pitch", "throttle", "yaw", "arm")
