"""The whole system: both architectures convert, and it takes only a Config. The system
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


def test_the_top_level_takes_only_a_config():
    assert rejection(lambda: Gyrostab("default")) == (
        TypeError, "config must be a Config, not 'default'")
    assert RECEIVER_CHANNELS == ("roll", "pitch", "throttle", "yaw", "arm")
