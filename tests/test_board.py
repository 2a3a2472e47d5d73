"""The Spartan-3 Starter Board: the ISE project's files for both parts and both DCM
architectures (ISE itself is not run here), and the pins they place."""

import pytest
from amaranth.build import Pins, Subsignal

from boards.spartan3_starter import (CONFIGURATION_PINS, ESC_PINS, RECEIVER_PINS,
                                     Spartan3Starter1000Platform, Spartan3StarterPlatform,
                                     build_ise)
from gyrostab.cli import main
from hdl.params import Config


@pytest.mark.parametrize("platform, part, architecture", [
    (Spartan3StarterPlatform, "xc3s200ft256-4", "paper"),
    (Spartan3Starter1000Platform, "xc3s1000ft256-4", "minimal"),
])
def test_ise_project(tmp_path, platform, part, architecture):
    files = build_ise(str(tmp_path), Config(architecture=architecture), platform())
    assert set(files) >= {"gyrostab.v", "gyrostab.ucf", "gyrostab.xst", "gyrostab.prj",
                          "build_gyrostab.sh", "build_gyrostab.bat"}
    ucf = (tmp_path / "gyrostab.ucf").read_text()
    # The 50 MHz clock on T9 with its 20 ns period; RS-232 TXD R13, RXD T13; reset BTN3.
    for line in ('NET "clk50_0__io" LOC=T9;', 'NET "uart_0__tx__io" LOC=R13;',
                 'NET "uart_0__rx__io" LOC=T13;', 'NET "reset_0__io" LOC=L14;',
                 '=PERIOD "PRDclk50_0__io" 20.0 ns HIGH 50%;'):
        assert line in ucf
    # The receiver on B1 pins 4-8 and the ESCs on B1 pins 9-12.
    b1 = {4: "C10", 5: "T3", 6: "E10", 7: "N11", 8: "C11", 9: "P10", 10: "D11", 11: "R10",
          12: "C12"}
    for k, pin in enumerate(RECEIVER_PINS):
        assert f'NET "receiver_0__io<{k}>" LOC={b1[pin]};' in ucf
    for k, pin in enumerate(ESC_PINS):
        assert f'NET "esc_0__io<{k}>" LOC={b1[pin]};' in ucf
    # The telemetry's TX on A2 pin 4 (both sources: E6).
    assert 'NET "telemetry_0__io" LOC=E6;' in ucf
    assert ucf.count("IOSTANDARD=LVCMOS33") == ucf.count(" LOC=")
    xst = (tmp_path / "gyrostab.xst").read_text()
    assert f"-p {part}" in xst and "-top gyrostab" in xst
    assert "verilog work gyrostab.v" in (tmp_path / "gyrostab.prj").read_text()
    verilog = (tmp_path / "gyrostab.v").read_text()
    assert "module gyrostab(" in verilog
    script = (tmp_path / "build_gyrostab.sh").read_text()
    for tool in ("xst", "ngdbuild", "map", "par", "bitgen"):
        assert tool in script


def test_ise_command(tmp_path, capsys):
    assert main(["ise", "--out", str(tmp_path), "--part", "xc3s1000"]) == 0
    assert "run build_gyrostab.sh" in capsys.readouterr().out
    assert "-p xc3s1000ft256-4" in (tmp_path / "gyrostab.xst").read_text()


def _pins(resource):
    """Every pin name of ``resource`` and its subsignals."""
    names = []
    for io in resource.ios:
        if isinstance(io, Pins):        # PinsN makes a Pins too
            names += io.names
        elif isinstance(io, Subsignal):
            names += _pins(io)
    return names


def test_no_pin_is_used_twice():
    """A typo that puts two signals on one ball would pass every other test."""
    platform = Spartan3StarterPlatform()
    connector_pins = [pin for connector in platform.connectors.values()
                      for pin in connector.mapping.values()]
    assert len(connector_pins) == len(set(connector_pins))
    fixed = [pin for resource in platform.resources.values() for pin in _pins(resource)
             if ":" not in pin]         # the ones not on a connector
    assert len(fixed) == len(set(fixed))
    assert not set(fixed) & set(connector_pins)
    for connector in (("a", 2), ("b", 1)):                      # pins 4-35
        assert sorted(map(int, platform.connectors[connector].mapping)) == list(range(4, 36))


def test_no_configuration_pin_is_offered_as_io():
    """Connector pins 36-40 are the configuration PROM's balls; nothing may claim them."""
    platform = Spartan3StarterPlatform()
    used = {pin for connector in platform.connectors.values()
            for pin in connector.mapping.values()}
    used |= {pin for resource in platform.resources.values() for pin in _pins(resource)}
    assert not used & set(CONFIGURATION_PINS)
