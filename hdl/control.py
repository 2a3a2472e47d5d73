"""The pilot's stick commands, the stabilisation control law and the motor mixer (paper,
"Radio Receiver Interface" and "Control Loop", Fig. 8).

The receiver's pulse widths become commands: roll and pitch angles over +-S degrees at full
deflection (S from the drift budget of eq. 13, :func:`hdl.params.stick_scale`), a yaw rate,
and the throttle, which passes through to the mixer.

Fig. 8 is not in the text we have; from the prose ("feedback loops ... to stabilize the
vehicle based on the measured angular rate and the derived attitude angles", a lead
compensator, roll and pitch identical, gains "of the form K = alpha x 2**beta ... using only
multipliers and shift operations") the diagram is, per roll and pitch axis::

    phi_c --(+)--> e --> [lead: v = v' - P v' + K (e - e') + Z e'] --(+)--> u_roll --> mixer
    phi ----(-)^                                                     (-)^
    p -----------------------------------------------------[Kr]--------'

and for yaw ``r_c --(+)--> [Ky] --> u_yaw`` with ``r --(-)^`` (rate feedback only: the pilot
holds the heading). The mixer of the "+" configuration adds the throttle:
front = T + u_pitch + u_yaw, right = T - u_roll - u_yaw, back = T - u_pitch + u_yaw,
left = T + u_roll - u_yaw, each limited to the ESC command range. :mod:`sim.control` holds the
equations, the fixed-point formats and the bit-accurate model; :mod:`sim.gains` the design.

Hardware: one MULT18X18 and one accumulator run a 51-step program per sensor update from
a ROM in a block RAM (each step's constant in its word), on a 14-word register file in
distributed RAM (the inputs, the lead states and the sticks' centre; results overwrite
inputs already used). A step takes several registered cycles, one per stage (fetch,
operand read, product, accumulation, write; for a load: fetch, selection, limit, write),
with no overlap between steps, so that no stage waits on another's combinational path
and no step can see a result before it is written (the frame's 150 000 cycles leave
ample time; in one cycle per step, ROM, register file, multiplier and accumulator were
the system's critical path). The inputs are loaded one word per step while the input
waits on ``i`` (the sticks limited to their range as they pass); then differences,
products and the mixer's sums all go through the multiplier (a sum as products by one),
with one rounding and saturation per result: the accumulator starts at half a unit, so
the final shift rounds. Every gain alpha x 2**beta becomes the 17-bit constant alpha x
2**(beta + S), with S the largest right shift among the gains, and every result the
accumulator shifted right by S: the paper's "multipliers and shift operations", one of
each.
"""

from typing import NamedTuple, Optional

from amaranth.hdl import Module, Signal, Mux, Array, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out
from amaranth.utils import bits_for

from .params import ControlGains, StickMapping, STATE_BITS, command_frac_bits


__all__ = ["control_input_layout", "control_output_layout", "ControlLaw"]


ANGLE_BITS = 16         # Q2.14 radians, the attitude core's Euler angles
RATE_BITS = 16          # Q3.12 rad/s


STICK_BITS = 17        # receiver pulse widths in cycles (hdl.pwm.ReceiverCapture.width)


class Load(NamedTuple):
    """A program step: copy the input ``word`` into the register file (the sticks limited to
    their range, the throttle from there to ``(w - low) 2**FR``)."""
    word: str


class Mac(NamedTuple):
    """A program step: add ``source x constant`` (``-constant`` with ``negate``) to the
    accumulator, restarted by ``first``; ``old`` marks a read of the last update's state
    (zero after ``clear``); ``write`` names where the result goes, a word or ``motorN``
    (None: keep accumulating)."""
    source: str
    constant: str
    negate: bool = False
    first: bool = False
    old: bool = False
    write: Optional[str] = None


def control_input_layout():
    """One update's inputs: attitude (Q2.14), body rates (Q3.12), the receiver's pulse widths
    in cycles (roll, pitch, throttle, yaw: its channel order), and ``clear`` (zero the lead
    states: while disarmed)."""
    angle, rate = signed(ANGLE_BITS), signed(RATE_BITS)
    return data.StructLayout({
        "roll": angle, "pitch": angle, "p": rate, "q": rate, "r": rate,
        "sticks": data.ArrayLayout(unsigned(STICK_BITS), 4), "clear": 1})


def control_output_layout(span):
    """The motor commands (front, right, back, left) in PWM cycles, and whether any result
    saturated or was limited."""
    return data.StructLayout({
        "motors": data.ArrayLayout(unsigned(bits_for(span)), 4),
        "saturated": 1})


class ControlLaw(wiring.Component):
    """The stick mapping, control law and mixer of the module docstring, bit for bit
    :class:`sim.control.ControlModel`.

    Parameters
    ----------
    gains : ControlGains
        In raw units (:mod:`hdl.params`; the equations in :mod:`sim.control`).
    sticks : StickMapping
        Receiver widths to commands (:func:`hdl.params.stick_mapping`).
    span : int
        The ESC command range in cycles (:attr:`hdl.pwm.PWMOutputs.span_cycles`).

    Members
    -------
    i : ``In(stream.Signature(control_input_layout()))``
    o : ``Out(stream.Signature(control_output_layout(span)))``
        One output per input, :attr:`latency` cycles after it is offered.

    Raises
    ------
    ValueError
        If a gain's constant does not fit the multiplier's 18-bit signed operand.
    """
    def __init__(self, gains, sticks, span=50_000):
        if not isinstance(gains, ControlGains):
            raise TypeError(f"gains must be ControlGains, not {gains!r}")
        if not isinstance(sticks, StickMapping):
            raise TypeError(f"sticks must be a StickMapping, not {sticks!r}")
        self._frac_bits = command_frac_bits(span)
        self._gains, self._sticks, self._span = gains, sticks, span
        named = gains.items() + [("stick", sticks.angle), ("yaw_stick", sticks.yaw)]
        # One right shift S for every result; each gain the integer alpha * 2**(beta + S).
        self._shift = max([0] + [-g.beta for _, g in named if g.alpha])
        if self._shift > STATE_BITS - 2:
            raise ValueError(f"the gains need a right shift of {self._shift}: their range "
                             f"is too wide for one {STATE_BITS}-bit multiplier operand")
        self._constants = {"one": 1 << self._shift}
        for name, g in named:
            k = g.alpha << (g.beta + self._shift) if g.alpha else 0
            if k >= 1 << (STATE_BITS - 1):
                raise ValueError(
                    f"gain {name} = {g.alpha} x 2**{g.beta} overflows the multiplier: with "
                    f"the shift {self._shift} of the smallest gain it needs {k.bit_length()} "
                    f"bits, more than {STATE_BITS - 1}")
            self._constants[name] = k
        for name, cycles in (("centre", sticks.centre + sticks.half), ("low", sticks.low + span)):
            if cycles >= 1 << STICK_BITS:
                raise ValueError(f"sticks.{name} reaches {cycles} cycles: more than the "
                                 f"{STICK_BITS}-bit receiver widths hold")
        super().__init__({
            "i": In(stream.Signature(control_input_layout())),
            "o": Out(stream.Signature(control_output_layout(span))),
        })

    @property
    def gains(self):
        return self._gains

    @property
    def sticks(self):
        return self._sticks

    @property
    def span(self):
        return self._span

    @property
    def shift(self):
        return self._shift

    # The register file: the inputs, the state, and two constants. Results reuse input words
    # once the input is used: the commands over the sticks, e over the commands, de over the
    # angles, u over the rates.
    _WORDS = ("roll", "pitch", "p", "q", "r", "stick_roll", "stick_pitch", "stick_throttle",
              "stick_yaw", "e_prev_roll", "e_prev_pitch", "v_roll", "v_pitch", "centre")
    _ALIAS = {"roll_cmd": "stick_roll", "pitch_cmd": "stick_pitch",
              "throttle": "stick_throttle", "yaw_rate_cmd": "stick_yaw",
              "e_roll": "stick_roll", "e_pitch": "stick_pitch",
              "de_roll": "roll", "de_pitch": "pitch", "u_roll": "p", "u_pitch": "q",
              "u_yaw": "r"}
    _INPUTS = _WORDS[:9]
    # The loads that limit the sticks: to the deflection's range, and the throttle's.
    _CLAMP = {"stick_roll": 1, "stick_pitch": 1, "stick_yaw": 1, "stick_throttle": 2}

    def _program(self):
        """The steps, each a :class:`Load` or a :class:`Mac`."""
        program = [Load(word) for word in self._INPUTS]
        # The pilot's commands: G (w - c) for the sticks.
        for word, gain in (("roll_cmd", "stick"), ("pitch_cmd", "stick"),
                           ("yaw_rate_cmd", "yaw_stick")):
            program += [Mac(word, gain, first=True),
                        Mac("centre", gain, negate=True, write=word)]
        for axis, rate in (("roll", "p"), ("pitch", "q")):
            program += [
                # e = command - angle
                Mac(f"{axis}_cmd", "one", first=True),
                Mac(axis, "one", negate=True, write=f"e_{axis}"),
                # de = e - e'
                Mac(f"e_{axis}", "one", first=True),
                Mac(f"e_prev_{axis}", "one", negate=True, old=True, write=f"de_{axis}"),
                # v = v' - P v' + K de + Z e'
                Mac(f"v_{axis}", "one", first=True, old=True),
                Mac(f"v_{axis}", "lead_pole", negate=True, old=True),
                Mac(f"de_{axis}", "lead_gain"),
                Mac(f"e_prev_{axis}", "lead_zero", old=True, write=f"v_{axis}"),
                # e' = e, for the next update
                Mac(f"e_{axis}", "one", first=True, write=f"e_prev_{axis}"),
                # u = v - Kr rate
                Mac(f"v_{axis}", "one", first=True),
                Mac(rate, "rate", negate=True, write=f"u_{axis}"),
            ]
        program += [Mac("yaw_rate_cmd", "yaw", first=True),
                    Mac("r", "yaw", negate=True, write="u_yaw")]
        # The mixer of the module docstring: throttle + (-)u_pitch or u_roll + (-)u_yaw.
        mix = [(("u_pitch", False), ("u_yaw", False)), (("u_roll", True), ("u_yaw", True)),
               (("u_pitch", True), ("u_yaw", False)), (("u_roll", False), ("u_yaw", True))]
        for n, ((a, na), (b, nb)) in enumerate(mix):
            program += [Mac("throttle", "one", first=True),
                        Mac(a, "one", negate=na),
                        Mac(b, "one", negate=nb, write=f"motor{n}")]
        return program

    def _word(self, name):
        return self._WORDS.index(self._ALIAS.get(name, name))

    #: Cycles per step: a load is fetched, its input word selected, limited, then offset and
    #: written; a product is fetched, its operands read, multiplied, then accumulated.
    LOAD_CYCLES, MAC_CYCLES = 4, 4

    @property
    def latency(self):
        """Cycles from the input's first cycle on ``i`` to its output on ``o``: one to see
        it, :attr:`LOAD_CYCLES` per load (the last one takes it), :attr:`MAC_CYCLES` per
        product and one per result written."""
        program = self._program()
        macs = [step for step in program if isinstance(step, Mac)]
        return (1 + self.LOAD_CYCLES * (len(program) - len(macs))
                + self.MAC_CYCLES * len(macs) + sum(1 for step in macs if step.write))

    def elaborate(self, platform):
        m = Module()
        span, fr, s = self._span, self._frac_bits, self._shift
        sticks = self._sticks
        program = self._program()
        rom_layout = data.StructLayout({
            "load": 1, "clamp": 2, "word": range(len(self._WORDS)), "k": signed(STATE_BITS),
            "first": 1, "old": 1, "mix": 1, "write": 1, "dst": range(len(self._WORDS)),
            "motor": 1, "last": 1})
        rows = []
        for n, step in enumerate(program):
            row = {"last": n == len(program) - 1}
            if isinstance(step, Load):
                row.update(load=1, word=self._word(step.word), dst=self._word(step.word),
                           clamp=self._CLAMP.get(step.word, 0))
            else:
                write = step.write
                # A subtraction is a product by -k, so that the multiplier takes the sign
                # and the accumulator only ever adds.
                k = self._constants[step.constant]
                row.update(word=self._word(step.source), k=-k if step.negate else k,
                           first=int(step.first), old=int(step.old), write=write is not None)
                # Every motor's sum, and no other, starts with the throttle times one.
                row["mix"] = step.first and step.source == "throttle" and step.constant == "one"
                if write and write.startswith("motor"):
                    row.update(motor=1, dst=int(write[5:]))
                elif write:
                    row["dst"] = self._word(write)
            rows.append(row)
        # The program in a block RAM (as LUTs it took about 100, Yosys), read on the program
        # counter's next value, so that its output is the step at ``pc`` in every cycle.
        m.submodules.program = rom = Memory(shape=rom_layout, depth=len(rows), init=rows,
                                            attrs={"rom_style": "block"})
        init = [0] * len(self._WORDS)
        init[self._WORDS.index("centre")] = sticks.centre
        m.submodules.rf = rf = Memory(shape=signed(STATE_BITS), depth=len(self._WORDS),
                                      init=init)
        pc = Signal(range(len(program)))
        pc_next = Signal.like(pc)
        fetch = rom.read_port()
        read = rf.read_port(domain="comb")
        write = rf.write_port()
        # The step being run, registered: every stage below starts from a register.
        step = Signal(rom_layout)
        m.d.comb += [pc_next.eq(pc), fetch.addr.eq(pc_next), read.addr.eq(step.word),
                     write.addr.eq(step.dst)]
        m.d.sync += pc.eq(pc_next)

        clear = Signal()
        motors = [Signal(unsigned(bits_for(span)), name=f"motor{n}") for n in range(4)]
        saturated = Signal()

        # The inputs, by word, the sticks limited to their range as they are loaded.
        i = self.i.payload
        loaded = Signal(signed(STATE_BITS))
        lo = Mux(step.clamp == 1, sticks.centre - sticks.half, sticks.low)
        hi = Mux(step.clamp == 1, sticks.centre + sticks.half, sticks.low + span)
        # Limited in one cycle, offset and written in the next.
        limited = Signal(signed(STATE_BITS))
        load_value = Mux(step.clamp == 2, (limited - sticks.low) << fr, limited)

        # The multiplier's operands (the constant is the step's own field) and product, each
        # a register (the MULT18X18 alone in its cycle).
        x = Signal(signed(STATE_BITS))
        product = Signal(signed(2 * STATE_BITS))
        # The accumulator starts at half a unit of its result, so that the shift that takes
        # the result rounds it half up.
        acc = Signal(signed(2 * STATE_BITS + 2))
        half_law = (1 << (s - 1)) if s else 0
        half_mix = 1 << (s + fr - 1)
        start = Mux(step.mix, half_mix, half_law)

        law = Signal.like(acc)
        mix = Signal.like(acc)
        m.d.comb += [law.eq(acc >> s), mix.eq(acc >> (s + fr))]
        limit = (1 << (STATE_BITS - 1)) - 1
        # In range iff every bit from the result's sign bit up equals the accumulator's sign.
        top = acc[s + STATE_BITS - 1:]
        law_sat = ~(top.all() | ~top.any())
        law_value = Mux(law_sat, Mux(acc[-1], -limit - 1, limit), law[:STATE_BITS])
        mix_sat = (mix > span) | (mix < 0)
        mix_value = Mux(mix > span, span, Mux(mix < 0, 0, mix))

        with m.FSM():
            with m.State("IDLE"):
                with m.If(self.i.valid):
                    m.d.comb += pc_next.eq(0)
                    m.d.sync += [saturated.eq(0), clear.eq(i.clear)]
                    m.next = "FETCH"
            with m.State("FETCH"):
                m.d.sync += step.eq(fetch.data)
                m.next = "OPERANDS"
            with m.State("OPERANDS"):
                m.d.sync += [
                    loaded.eq(Array([i.roll, i.pitch, i.p, i.q, i.r, *i.sticks])[step.word]),
                    x.eq(Mux(step.old & clear, 0, read.data)),
                ]
                m.next = "MULTIPLY"
            with m.State("MULTIPLY"):
                with m.If(step.load):
                    m.d.sync += limited.eq(
                        Mux((step.clamp != 0) & (loaded < lo), lo,
                            Mux((step.clamp != 0) & (loaded > hi), hi, loaded)))
                    m.next = "LOAD"
                with m.Else():
                    m.d.sync += product.eq(x * step.k)
                    m.next = "ACCUMULATE"
            with m.State("LOAD"):
                # The input stays on i until its last word is loaded: then it is taken.
                m.d.comb += [write.data.eq(load_value), write.en.eq(1),
                             self.i.ready.eq(step.word == len(self._INPUTS) - 1)]
                m.d.comb += pc_next.eq(pc + 1)
                m.next = "FETCH"
            with m.State("ACCUMULATE"):
                m.d.sync += acc.eq(Mux(step.first, start, acc) + product)
                with m.If(step.write):
                    m.next = "WRITE"
                with m.Else():
                    m.d.comb += pc_next.eq(pc + 1)
                    m.next = "FETCH"
            with m.State("WRITE"):
                m.d.comb += pc_next.eq(pc + 1)
                with m.If(step.motor):
                    for n in range(4):
                        with m.If(step.dst == n):
                            m.d.sync += motors[n].eq(mix_value)
                    with m.If(mix_sat):
                        m.d.sync += saturated.eq(1)
                with m.Else():
                    m.d.comb += [write.data.eq(law_value), write.en.eq(1)]
                    with m.If(law_sat):
                        m.d.sync += saturated.eq(1)
                m.next = "FETCH"
                with m.If(step.last):
                    m.next = "OUTPUT"
            with m.State("OUTPUT"):
                m.d.comb += [
                    self.o.valid.eq(1),
                    self.o.payload.saturated.eq(saturated),
                    *[self.o.payload.motors[n].eq(motors[n]) for n in range(4)],
                ]
                with m.If(self.o.ready):
                    m.next = "IDLE"
        return m
