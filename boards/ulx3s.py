"""The Radiona ULX3S (Lattice ECP5 LFE5U-12F/25F/45F/85F, caBGA381, speed 6) and the system on
it, built with the open toolchain (``gyrostab bitstream``).

The platform is amaranth-boards' (:mod:`amaranth_boards.ulx3s`): its 25 MHz oscillator
``clk25`` (G2), LEDs ``led`` 0-7, buttons and the 56-pin header as connector ``gpio`` 0, whose
pins amaranth-boards names ``"N+"`` and ``"N-"`` (the board's GPn and GNn). The system's
signals are added here on that connector.

Pins. The balls come from amaranth-boards; two public ULX3S constraint sources agree with it
for every header pin used here: ``doc/constraints/ulx3s_v20.lpf`` of the board's repository
(emard/ulx3s; boards v2.x and v3.0.x) and the ``PIN-MAPPING.md`` table of ulx3s/ulx3s-pinout
(boards v3.1.6 and v3.1.7). The physical header numbers (J2 pin N) come from that table
alone, which gives them for the female right-angle header; the schematic itself was not read
here. The table marks J2's pins 1-2 and 19-20 as 3.3 V, 3-4, 21-22 and 37-38 as ground, 39 as
5 V in and 40 as 5 V out. GP/GN 14-17 (J2 5-12) share the on-board ADC's inputs (both
sources) and GP/GN 11-13 (J1) the ESP32's GPIOs (the .lpf; the table names 12-13), so
nothing is put there.

======================  ===========  =====  ======  ===========================
signal                  gpio 0 pin   GPIO   ball    J2 pin
======================  ===========  =====  ======  ===========================
GX1 RX (in)             ``18-``      GN18   H17     13 (from the shifter's R1OUT)
GX1 TX (out)            ``18+``      GP18   H18     14 (to the shifter's T1IN)
receiver roll           ``19-``      GN19   G18     15
receiver pitch          ``19+``      GP19   F17     16
receiver throttle       ``20-``      GN20   E17     17
receiver yaw            ``20+``      GP20   D18     18
receiver arm            ``21-``      GN21   D17     23
ESC front               ``21+``      GP21   C18     24
ESC right               ``22-``      GN22   C15     25
ESC back                ``22+``      GP22   B15     26
ESC left                ``23-``      GN23   C17     27
======================  ===========  =====  ======  ===========================

The telemetry's TX (MAVLink v2, 57600 baud 8N1 by default) goes to the on-board FTDI's
RXD, amaranth-boards' ``uart`` 0 ``tx`` (ball L4, "FPGA transmits to FTDI" in the board's
.lpf): the USB port that programs the board is then also a serial port a PC reads the
downlink from (``gyrostab telemetry /dev/ttyUSB0``), with no radio.

LEDs (amaranth-boards ``led`` 0-7): LED0 sensor OK, LED1 initialising, LED2 armed, LED3
failsafe, LED4 receiver OK, LED5 float overflow, LED6 control saturation, LED7 the PLL's lock.
The button ``button_fire`` 0 (FIRE1, R1, active high) resets the system through a reset
synchroniser, as does the PLL while it is not locked.

Electrically, every header pin is a 3.3 V LVCMOS ECP5 pin: the GX1's RS-232 (+-12 V) goes
through a MAX3232-class shifter powered from 3.3 V, and a receiver with 5 V outputs needs a
level shifter or a divider before it may drive a pin.
"""

from amaranth.build import Attrs, Pins, Resource, Subsignal
from amaranth.hdl import Cat, ClockDomain, ClockSignal, Const, Instance, Module, Signal
from amaranth.lib import io, wiring
from amaranth.lib.cdc import ResetSynchronizer
from amaranth.lib.wiring import In, Out
from amaranth_boards.ulx3s import (ULX3S_12F_Platform, ULX3S_25F_Platform,
                                   ULX3S_45F_Platform, ULX3S_85F_Platform)

from hdl.params import Config
from hdl.top import Gyrostab


__all__ = ["DEVICES", "RESOURCES", "PINS", "SystemPLL", "BoardTop", "Blinky", "ulx3s_platform"]


#: The board's parts, by the name amaranth-boards gives their platforms.
DEVICES = {"12F": ULX3S_12F_Platform, "25F": ULX3S_25F_Platform,
           "45F": ULX3S_45F_Platform, "85F": ULX3S_85F_Platform}

#: The system's signals on connector ``gpio`` 0 (module docstring's table): name, pins.
PINS = {
    "gx1_rx": "18-", "gx1_tx": "18+",
    "receiver": "19- 19+ 20- 20+ 21-",      # roll, pitch, throttle, yaw, arm
    "esc": "21+ 22- 22+ 23-",               # front, right, back, left
}

_GPIO = ("gpio", 0)
_LVCMOS33 = Attrs(IO_TYPE="LVCMOS33")
RESOURCES = [
    # RX idles high (a mark), so a disconnected shifter reads as an idle line.
    Resource("gx1", 0,
             Subsignal("rx", Pins(PINS["gx1_rx"], dir="i", conn=_GPIO), Attrs(PULLMODE="UP")),
             Subsignal("tx", Pins(PINS["gx1_tx"], dir="o", conn=_GPIO)),
             _LVCMOS33),
    # A missing receiver reads as no pulses, which the receiver capture times out on.
    Resource("receiver", 0, Pins(PINS["receiver"], dir="i", conn=_GPIO), _LVCMOS33,
             Attrs(PULLMODE="DOWN")),
    Resource("esc", 0, Pins(PINS["esc"], dir="o", conn=_GPIO), _LVCMOS33),
]


def ulx3s_platform(device="25F", **kwargs):
    """amaranth-boards' ULX3S platform for ``device`` (a key of :data:`DEVICES`), with
    :data:`RESOURCES` added; ``kwargs`` go to its constructor (``toolchain``).

    Raises
    ------
    ValueError
        For a device the board does not come with.
    """
    if device not in DEVICES:
        raise ValueError(f"device must be one of {', '.join(DEVICES)}, not {device!r}")
    platform = DEVICES[device](**kwargs)
    platform.add_resources(RESOURCES)
    return platform


class SystemPLL(wiring.Component):
    """The ECP5 PLL (EHXPLLL) making the 50 MHz system clock from the board's 25 MHz.

    The parameters are those ``yowasp-ecppll -i 25 -o 50`` (Project Trellis ecppll 1.4)
    printed: reference divisor 1, feedback divisor 2, CLKOP divisor 12, VCO 600 MHz,
    CLKOP 50 MHz; CLKOP_CPHASE 5, CLKOP_FPHASE 0, feedback from CLKOP, and its loop filter
    settings (ICP_CURRENT 12, LPF_RESISTOR 8, MFG_ENABLE_FILTEROPAMP 1, MFG_GMCREF_SEL 2).

    Members
    -------
    clk_in : ``In(1)``, 25 MHz
    clk_out : ``Out(1)``, 50 MHz
    locked : ``Out(1)``
    """
    #: Input and output frequencies, Hz.
    IN_FREQ = 25_000_000
    OUT_FREQ = 50_000_000

    def __init__(self):
        super().__init__({"clk_in": In(1), "clk_out": Out(1), "locked": Out(1)})

    def elaborate(self, platform):
        m = Module()
        m.submodules.pll = Instance(
            "EHXPLLL",
            a_FREQUENCY_PIN_CLKI="25", a_FREQUENCY_PIN_CLKOP="50",
            a_ICP_CURRENT="12", a_LPF_RESISTOR="8", a_MFG_ENABLE_FILTEROPAMP="1",
            a_MFG_GMCREF_SEL="2",
            p_PLLRST_ENA="DISABLED", p_INTFB_WAKE="DISABLED", p_STDBY_ENABLE="DISABLED",
            p_DPHASE_SOURCE="DISABLED", p_OUTDIVIDER_MUXA="DIVA", p_OUTDIVIDER_MUXB="DIVB",
            p_OUTDIVIDER_MUXC="DIVC", p_OUTDIVIDER_MUXD="DIVD",
            p_CLKI_DIV=1, p_CLKOP_ENABLE="ENABLED", p_CLKOP_DIV=12, p_CLKOP_CPHASE=5,
            p_CLKOP_FPHASE=0, p_FEEDBK_PATH="CLKOP", p_CLKFB_DIV=2,
            i_RST=Const(0), i_STDBY=Const(0), i_CLKI=self.clk_in, o_CLKOP=self.clk_out,
            i_CLKFB=self.clk_out, i_PHASESEL0=Const(0), i_PHASESEL1=Const(0),
            i_PHASEDIR=Const(1), i_PHASESTEP=Const(1), i_PHASELOADREG=Const(1),
            i_PLLWAKESYNC=Const(0), i_ENCLKOP=Const(0), o_LOCK=self.locked,
        )
        return m


def _check_constraint(value):
    if value is not None and not (isinstance(value, int) and value > 0):
        raise ValueError(f"clock_constraint must be a positive integer (Hz), not {value!r}")


def _leds(m, platform):
    """An output buffer on LEDs 0-7."""
    leds = [platform.request("led", k, dir="-") for k in range(8)]
    m.submodules.led = led = io.Buffer("o", sum(leds[1:], leds[0]))
    return led


def _system_clock(m, platform, pll, constraint):
    """Add the ``sync`` domain to ``m``, clocked by :class:`SystemPLL` from the oscillator
    (``pll``) or by the oscillator itself, constrained to ``constraint`` Hz unless None (the
    oscillator's resource constrains it then); returns the PLL's lock (``Const(1)`` without).
    """
    m.submodules.clk25 = clk25 = io.Buffer("i", platform.request("clk25", 0, dir="-"))
    m.domains.sync = ClockDomain("sync")
    # The constraint names this net; ``keep`` makes Yosys keep the name among its aliases
    # (it may name the net after a submodule's clock port), where nextpnr finds it.
    clk = Signal(attrs={"keep": 1})
    if pll:
        m.submodules.pll = pll = SystemPLL()
        m.d.comb += [pll.clk_in.eq(clk25.i), clk.eq(pll.clk_out)]
        locked = pll.locked
    else:
        m.d.comb += clk.eq(clk25.i)
        locked = Const(1)
    m.d.comb += ClockSignal("sync").eq(clk)
    if constraint is not None:
        platform.add_clock_constraint(clk, constraint)
    return locked


class BoardTop(wiring.Component):
    """:class:`hdl.top.Gyrostab` on the ULX3S's pins (module docstring), clocked by
    :class:`SystemPLL`, with the status LEDs and the reset button.

    Parameters
    ----------
    config : :class:`hdl.params.Config`
        The system's; with the PLL, its ``clk_freq`` must be the PLL's 50 MHz.
    pll : bool
        ``False`` bypasses the PLL: the system runs on the 25 MHz oscillator directly, with
        no check of ``clk_freq`` (for comparing the system with the one simulated at another
        clock; a board built so runs every duration at the oscillator's rate).
    clock_constraint : int or None
        Hz, the constraint placed on the system clock (default: ``config.clk_freq``);
        ``gyrostab fmax`` asks for more than the clock to measure the margin.

    Raises
    ------
    TypeError, ValueError
        For a ``config`` that is not a :class:`Config`, or a clock the PLL does not make.
    """

    def __init__(self, config=Config(), *, pll=True, clock_constraint=None):
        if not isinstance(config, Config):
            raise TypeError(f"config must be a Config, not {config!r}")
        if pll and config.clk_freq != SystemPLL.OUT_FREQ:
            raise ValueError(f"config.clk_freq must be {SystemPLL.OUT_FREQ} (the PLL's "
                             f"output) on the ULX3S, not {config.clk_freq}")
        _check_constraint(clock_constraint)
        self._config = config
        self._pll = pll
        self._constraint = clock_constraint
        self._system = Gyrostab(config)
        super().__init__({})

    @property
    def system(self):
        """The :class:`hdl.top.Gyrostab` behind the pins."""
        return self._system

    @property
    def clock_constraint(self):
        """Hz, the system clock's constraint."""
        if self._constraint is not None:
            return self._constraint
        return self._config.clk_freq if self._pll else SystemPLL.IN_FREQ

    def elaborate(self, platform):
        m = Module()
        locked = _system_clock(m, platform, self._pll,
                               self.clock_constraint if self._pll or self._constraint else None)
        m.submodules.button = button = io.Buffer(
            "i", platform.request("button_fire", 0, dir="-"))
        m.submodules.reset_sync = ResetSynchronizer(button.i | ~locked, domain="sync")

        m.submodules.system = system = self._system
        gx1 = platform.request("gx1", 0, dir="-")
        m.submodules.rx = rx = io.Buffer("i", gx1.rx)
        m.submodules.tx = tx = io.Buffer("o", gx1.tx)
        m.submodules.receiver = receiver = io.Buffer(
            "i", platform.request("receiver", 0, dir="-"))
        m.submodules.esc = esc = io.Buffer("o", platform.request("esc", 0, dir="-"))
        m.submodules.telemetry = telemetry = io.Buffer(
            "o", platform.request("uart", 0, dir="-").tx)
        led = _leds(m, platform)

        s = system.status
        m.d.comb += [
            system.rx.eq(rx.i), tx.o.eq(system.tx),
            system.receiver.eq(receiver.i), esc.o.eq(system.esc),
            telemetry.o.eq(system.telemetry),
            led.o.eq(Cat(s.sensor_ok, s.initialising, s.armed, s.failsafe, s.receiver_ok,
                         s.overflow, s.saturated, locked)),
        ]
        return m


class Blinky(wiring.Component):
    """A counter on the LEDs, clocked by :class:`SystemPLL`: the board's bring-up design, and
    the flow's in seconds (PLL, global clock, carry chain, I/O).

    Parameters
    ----------
    clock_constraint : int or None
        Hz, the constraint on its clock (default: the PLL's 50 MHz).
    """

    def __init__(self, clock_constraint=None):
        _check_constraint(clock_constraint)
        self._constraint = clock_constraint
        super().__init__({})

    @property
    def clock_constraint(self):
        """Hz, the clock's constraint."""
        return self._constraint or SystemPLL.OUT_FREQ

    def elaborate(self, platform):
        m = Module()
        locked = _system_clock(m, platform, True, self.clock_constraint)
        m.submodules.reset_sync = ResetSynchronizer(~locked, domain="sync")
        led = _leds(m, platform)
        # The top eight bits of a 32-bit count: LED7 toggles every 2**31 cycles (43 s).
        count = Signal(32)
        m.d.sync += count.eq(count + 1)
        m.d.comb += led.o.eq(count[24:])
        return m
