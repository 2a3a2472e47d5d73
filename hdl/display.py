"""The status display: four seven-segment digits of decimal status. Selected by the slide
switches, it shows the bias-initialisation countdown, roll and pitch in tenths of a degree,
and the error counters.

Ten times a second the selected value is converted, one step per cycle, and then shown until
the next conversion; the four digits are lit one at a time, 1 ms each.

* angles (Q2.14 radians) in tenths of a degree: ``round(a x 180 / pi x 10 / 2**14)``, the
  constant 572.958 / 16384 held as 36669 / 2**20 (0.0002 % off), shown as ``-12.3``: a minus
  sign on the leftmost digit (segment g), three digits, the point before the last;
  leading zeros are blank;
* the bias countdown (samples left) in tenths of a second at the sensor's rate;
* counters as they are.

Anything beyond what four digits show (|value| > 99.9 degrees, a countdown over 999.9 s, a
counter over 9999) shows as ``----``: the display never shows a wrong number.
"""

from amaranth.hdl import Module, Signal, Mux, Array, Const, signed
from amaranth.lib import data, enum, wiring
from amaranth.lib.wiring import In, Out

from .formats import check_clk_freq


__all__ = ["Page", "SEGMENTS", "MINUS", "StatusDisplay", "display_digits"]


#: Decimal digits on segments a-g (bit 0 = a), lit when 1.
SEGMENTS = (0x3f, 0x06, 0x5b, 0x4f, 0x66, 0x6d, 0x7d, 0x07, 0x7f, 0x6f)
MINUS = 0x40
BLANK = 0x00

# 180 / pi x 10 / 2**14 = 0.034970...: 36669 / 2**20.
_ANGLE_K, _ANGLE_SHIFT = 36669, 20


class Page(enum.Enum, shape=2):
    """What the value on :attr:`StatusDisplay.value` is."""
    ANGLE = 0       # Q2.14 radians, shown in tenths of a degree
    COUNTDOWN = 1   # samples, shown in tenths of a second
    COUNT = 2       # a counter


def _countdown_constant(sample_rate):
    # Tenths of a second per sample, 10 / f, as K / 2**20.
    return round(10 / sample_rate * (1 << _ANGLE_SHIFT))


def display_digits(page, value, sample_rate=1000 / 3):
    """The four digits' segment patterns (leftmost first) and the decimal point's position
    (digit index or None) for ``value`` on ``page``: the reference the gateware is tested
    against, in exact integer arithmetic."""
    if page == Page.ANGLE:
        tenths = (value * _ANGLE_K + (1 << (_ANGLE_SHIFT - 1))) >> _ANGLE_SHIFT
        signed_value, point = True, 2
    elif page == Page.COUNTDOWN:
        tenths = (value * _countdown_constant(sample_rate) + (1 << (_ANGLE_SHIFT - 1))) \
            >> _ANGLE_SHIFT
        signed_value, point = False, 2
    else:
        tenths, signed_value, point = value, False, None
    magnitude = abs(tenths)
    limit = 999 if signed_value else 9999
    if magnitude > limit:
        return [MINUS] * 4, None
    text = f"{magnitude:04d}"
    # Leading zeros are blank, up to the digit that carries the point (or the last one).
    last = 3 if point is None else point
    digits = [BLANK if k < last and set(text[:k + 1]) == {"0"} else SEGMENTS[int(d)]
              for k, d in enumerate(text)]
    if signed_value:
        digits[0] = MINUS if tenths < 0 else BLANK
    return digits, point


class StatusDisplay(wiring.Component):
    """The display of the module docstring.

    Parameters
    ----------
    clk_freq : int
        Hz; 1 ms and 100 ms must be whole numbers of cycles.
    sample_rate : float
        The sensor's rate, for the countdown (333.3 Hz).

    Members
    -------
    page : ``In(Page)``, value : ``In(signed(17))``
        What to show (the status's 16-bit angles and counters); taken at each conversion.
    over : ``In(1)``
        The value does not fit ``value``: show ``----``.
    segments : ``Out(7)``, dp : ``Out(1)``, anodes : ``Out(4)``
        Lit when 1 (the board inverts them); ``anodes[0]`` is the leftmost digit.
    digits : ``Out(ArrayLayout(7, 4))``, point : ``Out(3)``
        The patterns shown, leftmost first, and the point's digit (4: none), for tests.
    """
    def __init__(self, clk_freq=50_000_000, sample_rate=1000 / 3):
        self._clk = check_clk_freq(clk_freq)
        if self._clk % 1000:
            raise ValueError(f"clk_freq must be a whole number of kHz, not {clk_freq}")
        self._sample_rate = sample_rate
        super().__init__({
            "page": In(Page),
            "value": In(signed(17)),
            "over": In(1),
            "segments": Out(7),
            "dp": Out(1),
            "anodes": Out(4),
            "digits": Out(data.ArrayLayout(7, 4)),
            "point": Out(3, init=4),
        })

    @property
    def refresh_cycles(self):
        return self._clk // 10

    def elaborate(self, platform):
        m = Module()
        # The conversion: scale, then peel off thousands, hundreds, tens by subtraction.
        refresh = Signal(range(self.refresh_cycles))
        start = refresh == self.refresh_cycles - 1
        m.d.sync += refresh.eq(Mux(start, 0, refresh + 1))

        k = Mux(self.page == Page.ANGLE, _ANGLE_K, _countdown_constant(self._sample_rate))
        scaled = Signal(signed(17 + 17))
        m.d.comb += scaled.eq((self.value * k + (1 << (_ANGLE_SHIFT - 1))) >> _ANGLE_SHIFT)
        tenths = Mux(self.page == Page.COUNT, self.value, scaled)
        rest = Signal(range(10000))
        place = Signal(range(4))
        count = Signal(range(10))
        bcd = [Signal(4, name=f"bcd{k}") for k in range(3)]
        negative = Signal()
        page = Signal(Page)
        powers = [1000, 100, 10]

        with m.FSM():
            with m.State("WAIT"):
                with m.If(start):
                    magnitude = Mux(tenths < 0, -tenths, tenths)
                    limit = Mux(self.page == Page.ANGLE, 999, 9999)
                    m.d.sync += [negative.eq(tenths < 0), page.eq(self.page), place.eq(0),
                                 count.eq(0)]
                    with m.If(self.over | (magnitude > limit)):
                        m.d.sync += [self.digits[k].eq(MINUS) for k in range(4)]
                        m.d.sync += self.point.eq(4)
                    with m.Else():
                        m.d.sync += rest.eq(magnitude)
                        m.next = "DIGITS"
            with m.State("DIGITS"):
                power = Array(powers)[place]         # place is 0-2 here
                with m.If(rest >= power):
                    m.d.sync += [rest.eq(rest - power), count.eq(count + 1)]
                with m.Else():
                    for k in range(3):
                        with m.If(place == k):
                            m.d.sync += bcd[k].eq(count)
                    m.d.sync += [count.eq(0), place.eq(place + 1)]
                    with m.If(place == 2):
                        m.next = "SHOW"
            with m.State("SHOW"):
                table = Const(int("".join(f"{v:07b}" for v in reversed(SEGMENTS)), 2), 70)
                digits = [table.word_select(bcd[k], 7) for k in range(3)]
                digits.append(table.word_select(rest[:4], 7))
                # Leading zeros are blank, up to the digit with the point (or the last).
                last = Mux(page == Page.COUNT, 3, 2)
                zero = Const(1)
                for k in range(3):
                    zero = zero & (bcd[k] == 0)
                    digits[k] = Mux(zero & (k < last), BLANK, digits[k])
                m.d.sync += [self.digits[k].eq(digits[k]) for k in range(4)]
                with m.If(page == Page.ANGLE):
                    m.d.sync += self.digits[0].eq(Mux(negative, MINUS, BLANK))
                m.d.sync += self.point.eq(Mux(page == Page.COUNT, 4, 2))
                m.next = "WAIT"

        # The scan: one digit per millisecond.
        scan = Signal(range(self._clk // 1000))
        digit = Signal(2)
        with m.If(scan == self._clk // 1000 - 1):
            m.d.sync += [scan.eq(0), digit.eq(digit + 1)]
        with m.Else():
            m.d.sync += scan.eq(scan + 1)
        m.d.comb += [
            self.segments.eq(self.digits[digit]),
            self.dp.eq(self.point == digit),
            self.anodes.eq(Const(1, 4) << digit),
        ]
        return m
