"""The telemetry downlink: MAVLink v2 frames of the system's state on a dedicated 8N1 TX pin
(beyond the paper, whose "data recording [was] currently limited" and whose next step was "a
data telemetry system", Results and Conclusions).

Three parts, one concern each, in one component (:class:`Telemetry`):

* **Scheduler.** A millisecond clock (``time_boot_ms``; ``time_usec`` is the same clock x 1000,
  so microseconds at millisecond resolution) divides down to each message's rate, each with
  its own phase so that the slow messages do not fall due together; RAW_IMU falls due with
  every ``raw_imu_decimation``-th sensor data set. A due message waits in a flag until the
  encoder is free; the highest due one in :data:`hdl.params.TELEMETRY_MESSAGES`' order goes
  first. :class:`hdl.params.Config` rejects a schedule the baud rate cannot carry.
* **Payload builder.** A small program per message (:func:`programs`, read from a ROM) writes
  the payload bytes into a payload buffer: constants, 16-bit words (counters, status words,
  the GX1's raw words from their own buffer), the millisecond and microsecond time, angles
  and rates as IEEE float32 (converted serially: a 16-bit two's-complement value fits a
  float32's 24-bit significand, so the conversion is exact), and receiver and ESC widths in
  microseconds (``round(cycles * 1e6 / clk_freq)``, ties up, by a serial restoring division).
  It keeps the position after the last non-zero byte: v2's truncated length.
  **Consistency.** Every value the builder reads is a register that changes only with a
  strobe (a control update's snapshot, a receiver pulse, an ESC period boundary, a GX1
  packet, a counter step); if the message's own strobe fires while its payload is built, the
  build starts again, so one message holds one snapshot. The clock's ticks wait while a
  payload is built (up to three; they catch up after it). The builder only reads: nothing in
  the control path waits for it.
* **Encoder.** The frame goes to the UART from the header (STX 0xFD, length, incompat 0,
  compat 0, sequence, system id, component id 1, the 24-bit message id), the buffer and the
  checksum: CRC-16/MCRF4XX over everything after STX and then the message's CRC_EXTRA,
  low byte first.

Area: the float conversion and the microsecond division run one bit per cycle on shared
registers (some 20 cycles a value, against the thousands a byte takes on the wire); the
payload and the GX1's raw words sit in memories with synchronous reads (block RAM where the
synthesiser chooses it), not in registers.
"""

from amaranth.hdl import Module, Signal, Cat, Const, Mux, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out
from amaranth.utils import bits_for

from .arming import ArmState
from .formats import cycles_of
from .params import (Config, MAVLINK_STX, TELEMETRY_MESSAGES, DROP_RATE_WINDOW, WORDS,
                     baud_divisor)
from .uart import UARTTransmitter
from .uart_gx1 import word_layout


__all__ = ["Op", "programs", "telemetry_state_layout", "crc_mcrf4xx", "Telemetry",
           "MAV_TYPE_QUADROTOR", "MAV_AUTOPILOT_GENERIC", "MAV_STATE", "BASE_MODE",
           "BASE_MODE_ARMED", "SENSOR_GYRO", "SENSOR_RC", "MAVLINK_VERSION", "COMPONENT_ID",
           "PHASES"]


# common.xml, MAV_TYPE: 2 = MAV_TYPE_QUADROTOR; MAV_AUTOPILOT: 0 = MAV_AUTOPILOT_GENERIC.
MAV_TYPE_QUADROTOR = 2
MAV_AUTOPILOT_GENERIC = 0
# common.xml, MAV_STATE: BOOT 1, STANDBY 3, ACTIVE 4, CRITICAL 5.
MAV_STATE = {"BOOT": 1, "STANDBY": 3, "ACTIVE": 4, "CRITICAL": 5}
# common.xml, MAV_MODE_FLAG: MANUAL_INPUT_ENABLED 64 and STABILIZE_ENABLED 16 (the pilot
# flies through the stabilisation loops), SAFETY_ARMED 128.
BASE_MODE = 64 | 16
BASE_MODE_ARMED = 128
# common.xml, MAV_SYS_STATUS_SENSOR: 3D_GYRO 1, RC_RECEIVER 65536.
SENSOR_GYRO = 1
SENSOR_RC = 1 << 16
# common.xml, HEARTBEAT.mavlink_version: "MAVLink version, not writable by user, gets added
# by protocol because of magic data type: uint8_t_mavlink_version" (3 for MAVLink 2 common).
MAVLINK_VERSION = 3
# common.xml, MAV_COMPONENT: 1 = MAV_COMP_ID_AUTOPILOT1.
COMPONENT_ID = 1

#: Each message's phase within its period, as a fraction of it: the slow messages spread.
PHASES = {"ATTITUDE": (0, 1), "HEARTBEAT": (0, 1), "SYS_STATUS": (1, 2),
          "RC_CHANNELS": (1, 4), "SERVO_OUTPUT_RAW": (3, 4)}


class Op:
    """The payload builder's instructions: ``(op, arg)``."""
    END, CONST, ZEROS, WORD, TIME, FLOAT, USEC = range(7)


# The builder's sources. WORD: 0-3 the GX1 counters (checksum, framing, timeouts, overruns),
# 4 drop_rate_comm, 5 and 6 the sensor health word's halves, 7 base_mode | system_status << 8,
# RAW + k the GX1's raw word k. TIME: 0 milliseconds, 1 microseconds. FLOAT: roll, pitch,
# yaw (Q2.14), p, q, r (Q3.12). USEC: the receiver's five channels, then the four ESCs.
_RAW = 16
# GX1 protocol, raw words 0-2 magnetometer, 3-5 accelerometer, 6-8 angular rate; RAW_IMU
# sends acc, gyro, mag.
_IMU_ORDER = (3, 4, 5, 6, 7, 8, 0, 1, 2)


def programs():
    """Each message's payload program, by name: a list of ``(op, arg)`` ending in END."""
    c, z, w = (lambda v: (Op.CONST, v)), (lambda n: (Op.ZEROS, n)), (lambda s: (Op.WORD, s))
    u32 = lambda v: [c(v >> 8 * k & 0xff) if v >> 8 * k & 0xff else z(1) for k in range(4)]
    sensors = SENSOR_GYRO | SENSOR_RC
    return {
        # time_boot_ms, roll, pitch, yaw, rollspeed, pitchspeed, yawspeed
        "ATTITUDE": [(Op.TIME, 0)] + [(Op.FLOAT, k) for k in range(6)],
        # time_usec (u64: the clock's 32 bits, then zeros), acc, gyro, mag
        "RAW_IMU": [(Op.TIME, 1), z(4)] + [w(_RAW + k) for k in _IMU_ORDER],
        # custom_mode, type, autopilot, base_mode and system_status, mavlink_version
        "HEARTBEAT": [z(4), c(MAV_TYPE_QUADROTOR), z(1), w(7), c(MAVLINK_VERSION)],
        # present, enabled, health; load 0; voltage_battery UINT16_MAX and current_battery -1
        # (not measured); drop_rate_comm; errors_comm 0; errors_count1-4; battery_remaining
        # -1 (not measured)
        "SYS_STATUS": [*u32(sensors), *u32(sensors), w(5), w(6), z(2), *[c(0xff)] * 4, w(4),
                       z(2), w(0), w(1), w(2), w(3), c(0xff)],
        # time_boot_ms, chan1-5_raw, chan6-18_raw 0, chancount 5, rssi 255 (unknown)
        "RC_CHANNELS": [(Op.TIME, 0)] + [(Op.USEC, k) for k in range(5)] + [z(26), c(5),
                                                                           c(255)],
        # time_usec, servo1-4_raw, servo5-8_raw 0, port 0
        "SERVO_OUTPUT_RAW": [(Op.TIME, 1)] + [(Op.USEC, 5 + k) for k in range(4)] + [z(9)],
    }


_OP_BYTES = {Op.CONST: 1, Op.WORD: 2, Op.TIME: 4, Op.FLOAT: 4, Op.USEC: 2}


def _payload_len(program):
    return sum(arg if op == Op.ZEROS else _OP_BYTES[op] for op, arg in program)


def crc_mcrf4xx(crc, byte):
    """One byte into the CRC-16/MCRF4XX (MAVLink's X.25 ``crc_accumulate``) of ``crc``: for
    Amaranth values and Python ints alike."""
    tmp = (byte ^ crc) & 0xff
    tmp = (tmp ^ (tmp << 4)) & 0xff
    return ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xffff


def telemetry_state_layout(stick_bits=17, esc_bits=16):
    """What the downlink reports, as the top level hands it over: the last control update's
    angles (Q2.14) and rates (Q3.12), the arming state and health, the receiver's widths and
    the ESC outputs' variable widths in cycles, the GX1 counters."""
    return data.StructLayout({
        "roll": signed(16), "pitch": signed(16), "yaw": signed(16),
        "rates": data.ArrayLayout(signed(16), 3),
        "state": ArmState, "initialising": 1, "sensor_ok": 1, "receiver_ok": 1,
        "sticks": data.ArrayLayout(unsigned(stick_bits), 5),
        "esc": data.ArrayLayout(unsigned(esc_bits), 4),
        "counters": data.ArrayLayout(unsigned(16), 4),
    })


class Telemetry(wiring.Component):
    """The MAVLink v2 downlink of the module docstring.

    Parameters
    ----------
    config : :class:`hdl.params.Config`
        Its clock, ``telemetry_baud``, ``system_id``, rates, ``raw_imu_decimation``, the
        receiver's and ESCs' widths.

    Members
    -------
    state : ``In(telemetry_state_layout(...))``
        The values reported; each part changes only with its strobe below.
    attitude_new, sticks_new, esc_new : ``In(1)``
        Strobes: a control update's snapshot, a receiver pulse, an ESC period boundary.
    good : ``In(1)``
        A strobe per good GX1 packet (for drop_rate_comm).
    raw : ``In(stream.Signature(word_layout(), always_ready=True))``
        The GX1's words of every good packet (:attr:`hdl.uart_gx1.GX1Link.raw`).
    tx : ``Out(1)``
        The telemetry line, idle high.
    """
    def __init__(self, config=Config()):
        if not isinstance(config, Config):
            raise TypeError(f"config must be a Config, not {config!r}")
        self._config = c = config
        self._divisor = baud_divisor(c.clk_freq, c.telemetry_baud)
        self._ms = c.clk_freq // 1000
        self._stick_bits = bits_for(cycles_of("receiver_max", c.receiver_max, c.clk_freq))
        self._esc_min = cycles_of("esc_min", c.esc_min, c.clk_freq)
        self._esc_bits = bits_for(c.esc_span)
        self._us = c.telemetry_us
        super().__init__({
            "state": In(telemetry_state_layout(self._stick_bits, self._esc_bits)),
            "attitude_new": In(1), "sticks_new": In(1), "esc_new": In(1), "good": In(1),
            "raw": In(stream.Signature(word_layout(), always_ready=True)),
            "tx": Out(1, init=1),
        })

    @property
    def config(self):
        return self._config

    @property
    def divisor(self):
        """The telemetry UART's bit period in cycles."""
        return self._divisor

    def elaborate(self, platform):
        m = Module()
        c = self._config
        s = self.state
        names = [msg.name for msg in TELEMETRY_MESSAGES]
        progs = programs()
        n_msgs = len(names)

        m.submodules.uart = uart = UARTTransmitter(self._divisor)
        m.d.comb += self.tx.eq(uart.tx)

        # --- The program ROM ------------------------------------------------------------
        flat, starts = [], []
        for msg in TELEMETRY_MESSAGES:
            assert _payload_len(progs[msg.name]) == msg.payload_len, msg.name
            starts.append(len(flat))
            flat += progs[msg.name] + [(Op.END, 0)]
        pc = Signal(range(len(flat)))
        op, arg = Signal(3), Signal(8)
        # A block RAM, read a cycle after pc is set (FETCH), its word registered (LATCH)
        # before DECODE acts on it.
        m.submodules.program = rom = Memory(shape=11, depth=len(flat),
                                            init=[o | a << 3 for o, a in flat],
                                            attrs={"ram_style": "block"})
        rom_r = rom.read_port()
        m.d.comb += rom_r.addr.eq(pc)

        # --- The millisecond clock and the schedule -----------------------------------------
        prescaler = Signal(range(self._ms))
        pending = Signal(range(4))      # milliseconds that passed during a build
        time_ms, time_us = Signal(32), Signal(32)
        building = Signal()
        wrap = prescaler == self._ms - 1
        m.d.sync += prescaler.eq(Mux(wrap, 0, prescaler + 1))
        tick = Signal()
        m.d.comb += tick.eq((pending != 0) & ~building)
        with m.If(wrap & ~tick):
            m.d.sync += pending.eq(pending + 1)
        with m.Elif(~wrap & tick):
            m.d.sync += pending.eq(pending - 1)
        with m.If(tick):
            m.d.sync += [time_ms.eq(time_ms + 1), time_us.eq(time_us + 1000)]

        due = Signal(n_msgs)
        take = Signal(n_msgs)           # the message whose build starts (one-hot)
        falls_due = Signal(n_msgs)
        periods = {}
        for k, msg in enumerate(TELEMETRY_MESSAGES):
            if msg.rate is not None:
                periods.setdefault(1000 // getattr(c, msg.rate), []).append(k)
        for period, members in periods.items():
            count = Signal(range(period), name=f"ms_mod_{period}")
            with m.If(tick):
                m.d.sync += count.eq(Mux(count == period - 1, 0, count + 1))
            for k in members:
                num, den = PHASES[names[k]]
                m.d.comb += falls_due[k].eq(tick & (count == period * num // den))
        raw_k = names.index("RAW_IMU")
        decimation = c.raw_imu_decimation
        packets = Signal(range(decimation))
        packet_done = self.raw.valid & (self.raw.payload.index == WORDS - 1)
        writing = Signal()              # between a packet's first and last raw word
        with m.If(self.raw.valid):
            m.d.sync += writing.eq(self.raw.payload.index != WORDS - 1)
        with m.If(packet_done):
            m.d.sync += packets.eq(Mux(packets == decimation - 1, 0, packets + 1))
        m.d.comb += falls_due[raw_k].eq(packet_done & (packets == decimation - 1))
        m.d.sync += due.eq(due & ~take | falls_due)
        ready_set = Signal(n_msgs)      # due, and RAW_IMU not while a packet comes in
        held = Mux(writing | self.raw.valid, Const(1 << raw_k, n_msgs), 0)
        m.d.comb += ready_set.eq(due & ~held)

        # --- The GX1's raw words and the counters' strobes --------------------------------
        m.submodules.raw_words = raw_mem = Memory(shape=16, depth=16, init=[],
                                                  attrs={"ram_style": "block"})
        raw_w = raw_mem.write_port()
        raw_r = raw_mem.read_port()
        m.d.comb += [raw_w.addr.eq(self.raw.payload.index), raw_w.data.eq(self.raw.payload.word),
                     raw_w.en.eq(self.raw.valid & (self.raw.payload.index < 9)),
                     raw_r.addr.eq(arg[:4])]
        lsbs = Signal(4)
        m.d.sync += lsbs.eq(Cat(s.counters[k][0] for k in range(4)))
        steps = Signal(4)
        m.d.comb += steps.eq(lsbs ^ Cat(s.counters[k][0] for k in range(4)))
        rejected = steps[0] | steps[1]
        candidates = Signal(range(DROP_RATE_WINDOW))
        rejects = Signal(range(DROP_RATE_WINDOW + 1))
        drop_rate = Signal(16)
        counted = Signal.like(rejects)
        m.d.comb += counted.eq(rejects + rejected)
        with m.If(self.good | rejected):
            with m.If(candidates == DROP_RATE_WINDOW - 1):
                # c% = rejected / 625 x 10000 = rejected x 16
                m.d.sync += [drop_rate.eq(counted << 4), candidates.eq(0), rejects.eq(0)]
            with m.Else():
                m.d.sync += [candidates.eq(candidates + 1), rejects.eq(counted)]

        # --- Sources -------------------------------------------------------------------
        system_status = Mux(s.state == ArmState.FAILSAFE, MAV_STATE["CRITICAL"],
                            Mux(s.state == ArmState.ARMED, MAV_STATE["ACTIVE"],
                                Mux(s.initialising, MAV_STATE["BOOT"], MAV_STATE["STANDBY"])))
        base_mode = Mux(s.state == ArmState.ARMED, BASE_MODE | BASE_MODE_ARMED, BASE_MODE)
        word, raw_word = Signal(16), Signal(16)
        with m.Switch(arg):
            for k in range(4):
                with m.Case(k):
                    m.d.comb += word.eq(s.counters[k])
            with m.Case(4):
                m.d.comb += word.eq(drop_rate)
            with m.Case(5):
                m.d.comb += word.eq(s.sensor_ok)
            with m.Case(6):
                m.d.comb += word.eq(s.receiver_ok)
            with m.Case(7):
                m.d.comb += word.eq(Cat(base_mode[:8], system_status[:8]))
            with m.Default():
                m.d.comb += word.eq(raw_word)
        fixed = Signal(signed(16))
        values = [s.roll, s.pitch, s.yaw, *[s.rates[k] for k in range(3)]]
        with m.Switch(arg[:3]):
            for k, v in enumerate(values):
                with m.Case(k):
                    m.d.comb += fixed.eq(v)
        width = Signal(max(self._stick_bits, self._esc_bits))
        picked = Signal.like(width)         # registered: the multiplexer and the offset's
                                            # sum in one cycle were a critical path
        widths = [s.sticks[k] for k in range(5)] + [s.esc[k] for k in range(4)]
        with m.Switch(arg[:4]):
            for k, v in enumerate(widths):
                with m.Case(k):
                    m.d.comb += width.eq(v)
        # --- The payload builder and the encoder -------------------------------------------
        m.submodules.payload = payload_mem = Memory(shape=8, depth=64, init=[],
                                                    attrs={"ram_style": "block"})
        pw = payload_mem.write_port()
        pr = payload_mem.read_port()
        msg = Signal(range(n_msgs))
        index = Signal(range(64))           # the next payload byte
        length = Signal(range(64))          # after the last non-zero one
        out = Signal(32)                    # the bytes an instruction writes, LSB first
        left = Signal(range(64))            # how many
        dirty = Signal()
        sequence = Signal(8)
        # The serial converters' registers: the float's significand and its shift count;
        # the division's dividend (quotient) and remainder.
        p, q = self._us
        fsign, norm, shifts, frac14 = Signal(), Signal(16), Signal(4), Signal()
        dividend_bits = bits_for(((1 << self._stick_bits) + self._esc_min) * p + q)
        quotient = Signal(dividend_bits)
        remainder = Signal(bits_for(q) + 1)
        rounds = Signal(range(dividend_bits + 1))

        # Each message's strobe: its values changed.
        strobes = {"ATTITUDE": self.attitude_new, "RAW_IMU": self.raw.valid,
                   "HEARTBEAT": Const(0), "SYS_STATUS": steps.any() | self.good,
                   "RC_CHANNELS": self.sticks_new, "SERVO_OUTPUT_RAW": self.esc_new}
        relevant = Signal()
        m.d.comb += relevant.eq(Cat(strobes[name] for name in names).bit_select(msg, 1))
        with m.If(building & relevant):
            m.d.sync += dirty.eq(1)

        def begin(k):
            # v2 truncation keeps at least the payload's first byte.
            m.d.sync += [msg.eq(k), pc.eq(starts[k]), index.eq(0), length.eq(1), dirty.eq(0)]

        k_byte = Signal(range(10))          # the header byte being sent
        crc = Signal(16, init=0xffff)
        # The payload memory reads index; a cycle later its byte is registered, and a cycle
        # after that sent.
        primed = Signal(range(3))
        payload_byte = Signal(8)
        msgids = Signal(24)
        extra = Signal(8)
        with m.Switch(msg):
            for k, entry in enumerate(TELEMETRY_MESSAGES):
                with m.Case(k):
                    m.d.comb += [msgids.eq(entry.msgid), extra.eq(entry.crc_extra)]
        m.d.comb += [pw.addr.eq(index), pw.data.eq(out[:8]), pr.addr.eq(index)]

        header = Signal(8)
        with m.Switch(k_byte):
            with m.Case(0):
                m.d.comb += header.eq(MAVLINK_STX)
            with m.Case(1):
                m.d.comb += header.eq(length)
            with m.Case(4):
                m.d.comb += header.eq(sequence)
            with m.Case(5):
                m.d.comb += header.eq(c.system_id)
            with m.Case(6):
                m.d.comb += header.eq(COMPONENT_ID)
            with m.Case(7):
                m.d.comb += header.eq(msgids[:8])
            with m.Case(8):
                m.d.comb += header.eq(msgids[8:16])
            with m.Case(9):
                m.d.comb += header.eq(msgids[16:])
            with m.Default():               # incompat_flags, compat_flags: 0
                m.d.comb += header.eq(0)

        def send(byte, then):
            m.d.comb += [uart.i.payload.eq(byte), uart.i.valid.eq(1)]
            with m.If(uart.i.ready):
                m.d.sync += crc.eq(crc_mcrf4xx(crc, byte))
                then()

        with m.FSM():
            with m.State("IDLE"):
                with m.If(ready_set.any()):
                    for k in range(n_msgs):
                        prior = ready_set[:k] == 0 if k else Const(1)
                        with m.If(ready_set[k] & prior):
                            m.d.comb += take[k].eq(1)
                            begin(k)
                    m.next = "FETCH"
            with m.State("FETCH"):                 # the program memory reads pc
                m.d.comb += building.eq(1)
                m.next = "LATCH"
            with m.State("LATCH"):
                m.d.comb += building.eq(1)
                m.d.sync += [op.eq(rom_r.data[:3]), arg.eq(rom_r.data[3:])]
                m.next = "DECODE"
            with m.State("DECODE"):
                m.d.comb += building.eq(1)
                with m.Switch(op):
                    with m.Case(Op.END):
                        with m.If(dirty | relevant):       # not one snapshot: again
                            with m.Switch(msg):
                                for k in range(n_msgs):
                                    with m.Case(k):
                                        begin(k)
                            m.next = "FETCH"
                        with m.Else():
                            m.d.sync += [k_byte.eq(0), crc.eq(0xffff)]
                            m.next = "HEADER"
                    with m.Case(Op.CONST):
                        m.d.sync += [out.eq(arg), left.eq(1), pc.eq(pc + 1)]
                        m.next = "WRITE"
                    with m.Case(Op.ZEROS):
                        m.d.sync += [out.eq(0), left.eq(arg), pc.eq(pc + 1)]
                        m.next = "WRITE"
                    with m.Case(Op.WORD):
                        m.next = "LOAD"         # the raw words' memory reads in this cycle,
                    with m.Case(Op.TIME):
                        m.d.sync += [out.eq(Mux(arg[0], time_us, time_ms)), left.eq(4),
                                     pc.eq(pc + 1)]
                        m.next = "WRITE"
                    with m.Case(Op.FLOAT):
                        m.d.sync += [fsign.eq(fixed < 0),
                                     norm.eq(Mux(fixed < 0, -fixed, fixed)),
                                     shifts.eq(0), frac14.eq(arg < 3), pc.eq(pc + 1)]
                        m.next = "FLOAT"
                    with m.Case(Op.USEC):
                        m.d.sync += [picked.eq(width), pc.eq(pc + 1)]
                        m.next = "SCALE"
            with m.State("LOAD"):                  # its word is registered,
                m.d.comb += building.eq(1)
                m.d.sync += raw_word.eq(raw_r.data)
                m.next = "SELECT"
            with m.State("SELECT"):                # and the source selected
                m.d.comb += building.eq(1)
                m.d.sync += [out.eq(word), left.eq(2), pc.eq(pc + 1)]
                m.next = "WRITE"
            with m.State("FLOAT"):
                m.d.comb += building.eq(1)
                with m.If((norm == 0) | norm[15]):
                    # 1.f x 2**(15 - shifts - frac): biased exponent 127 + 15 - shifts - frac
                    exponent = Mux(frac14, 127 + 15 - 14, 127 + 15 - 12) - shifts
                    m.d.sync += [out.eq(Mux(norm == 0, 0, Cat(Const(0, 8), norm[:15],
                                                               exponent[:8], fsign))),
                                 left.eq(4)]
                    m.next = "WRITE"
                with m.Else():
                    m.d.sync += [norm.eq(norm << 1), shifts.eq(shifts + 1)]
            with m.State("SCALE"):                 # the width picked a cycle before
                m.d.comb += building.eq(1)
                offset = Mux(arg >= 5, self._esc_min * p + q // 2, q // 2)
                scaled = sum(picked << b for b in range(p.bit_length()) if p >> b & 1)
                m.d.sync += [quotient.eq(scaled + offset), remainder.eq(0),
                             rounds.eq(dividend_bits if q > 1 else 0)]
                m.next = "DIVIDE"
            with m.State("DIVIDE"):
                m.d.comb += building.eq(1)
                with m.If(rounds == 0):
                    m.d.sync += [out.eq(quotient), left.eq(2)]
                    m.next = "WRITE"
                with m.Else():
                    # Restoring division: one quotient bit per cycle, MSB first.
                    trial = Cat(quotient[-1], remainder)
                    fits = trial >= q
                    m.d.sync += [remainder.eq(Mux(fits, trial - q, trial)),
                                 quotient.eq(Cat(fits, quotient[:-1])),
                                 rounds.eq(rounds - 1)]
            with m.State("WRITE"):
                m.d.comb += [building.eq(1), pw.en.eq(1)]
                m.d.sync += [index.eq(index + 1), out.eq(out >> 8), left.eq(left - 1)]
                with m.If(out[:8] != 0):
                    m.d.sync += length.eq(index + 1)
                with m.If(left == 1):
                    m.next = "FETCH"
            with m.State("HEADER"):
                with m.If(k_byte == 0):                 # STX is outside the checksum
                    m.d.comb += [uart.i.payload.eq(MAVLINK_STX), uart.i.valid.eq(1)]
                    with m.If(uart.i.ready):
                        m.d.sync += k_byte.eq(1)
                with m.Else():
                    def next_header():
                        m.d.sync += k_byte.eq(k_byte + 1)
                        with m.If(k_byte == 9):
                            m.d.sync += [index.eq(0), left.eq(length), primed.eq(0)]
                            m.next = "PAYLOAD"
                    send(header, next_header)
            with m.State("PAYLOAD"):
                with m.If(primed != 2):
                    m.d.sync += primed.eq(primed + 1)
                with m.If(primed == 1):
                    m.d.sync += payload_byte.eq(pr.data)
                with m.If(primed == 2):
                    def next_payload():
                        m.d.sync += [index.eq(index + 1), left.eq(left - 1), primed.eq(0)]
                        with m.If(left == 1):
                            m.next = "EXTRA"
                    send(payload_byte, next_payload)
            with m.State("EXTRA"):
                m.d.sync += crc.eq(crc_mcrf4xx(crc, extra))
                m.next = "CRC_LO"
            with m.State("CRC_LO"):
                m.d.comb += [uart.i.payload.eq(crc[:8]), uart.i.valid.eq(1)]
                with m.If(uart.i.ready):
                    m.next = "CRC_HI"
            with m.State("CRC_HI"):
                m.d.comb += [uart.i.payload.eq(crc[8:]), uart.i.valid.eq(1)]
                with m.If(uart.i.ready):
                    m.d.sync += sequence.eq(sequence + 1)
                    m.next = "IDLE"
        return m
