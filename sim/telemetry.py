"""The telemetry downlink's model: the MAVLink v2 frames :mod:`hdl.telemetry` sends, bit for
bit, from a snapshot of the system's state, its schedule on the link in time, the bytes on a
serial line, and ``.tlog`` files.

The encoder (:func:`payload`, :func:`frame`) is written from MAVLink's definitions with
``struct`` and Python floats, independently of the gateware: the v2 field order (largest
types first), little-endian fields, IEEE float32 angles and rates (a Q2.14 or Q3.12 word is
exact in float32), widths in microseconds ``round(cycles * 1e6 / clk_freq)`` with ties up,
trailing zero bytes of the payload dropped (the first kept), CRC-16/MCRF4XX over the frame
after STX and the message's CRC_EXTRA.

:class:`TelemetryModel` is the scheduler in time: a millisecond clock, each message due at
its rate and phase (RAW_IMU with every n-th sensor data set), the highest due message sent
whenever the link is free, each frame taking its bytes' time on the wire. The flights of
:mod:`sim.flight` feed it (:class:`FlightTelemetry`) and write its frames as a ``.tlog``: each
frame preceded by its 8-byte big-endian timestamp in microseconds (from the flight's start),
as MAVProxy writes them and pymavlink, MAVExplorer and QGroundControl read them.
"""

import bisect
import math
import struct
from dataclasses import dataclass
from fractions import Fraction

from hdl.params import MAVLINK_STX, TELEMETRY_MESSAGES, baud_divisor


__all__ = ["Snapshot", "crc16", "payload", "frame", "split_frames", "uart_bytes",
           "TelemetryModel", "FlightTelemetry", "write_tlog", "read_tlog", "FORMATS",
           "MESSAGES", "microseconds", "float32"]


#: Each message's base fields as ``struct`` formats, in v2 order (common.xml; sorted by type
#: size, stable): what the downlink fills.
FORMATS = {
    "HEARTBEAT": "<IBBBBB",             # custom_mode, type, autopilot, base_mode,
                                        # system_status, mavlink_version
    "SYS_STATUS": "<IIIHHhHHHHHHb",     # present, enabled, health, load, voltage_battery,
                                        # current_battery, drop_rate_comm, errors_comm,
                                        # errors_count1-4, battery_remaining
    "ATTITUDE": "<Iffffff",             # time_boot_ms, roll, pitch, yaw, roll/pitch/yawspeed
    "RC_CHANNELS": "<I18HBB",           # time_boot_ms, chan1-18_raw, chancount, rssi
    "SERVO_OUTPUT_RAW": "<I8HB",        # time_usec, servo1-8_raw, port
    "RAW_IMU": "<Q9h",                  # time_usec, x/y/zacc, x/y/zgyro, x/y/zmag
}
MESSAGES = {m.name: m for m in TELEMETRY_MESSAGES}

# common.xml: MAV_TYPE_QUADROTOR 2, MAV_AUTOPILOT_GENERIC 0; MAV_MODE_FLAG MANUAL_INPUT_ENABLED
# 64 | STABILIZE_ENABLED 16, SAFETY_ARMED 128; MAV_STATE BOOT 1, STANDBY 3, ACTIVE 4,
# CRITICAL 5; MAV_SYS_STATUS_SENSOR 3D_GYRO 1, RC_RECEIVER 65536; MAV_COMP_ID_AUTOPILOT1 1.
_QUADROTOR, _GENERIC, _MANUAL_STABILIZE, _ARMED = 2, 0, 80, 128
_STATUS = {"boot": 1, "standby": 3, "active": 4, "critical": 5}
_GYRO, _RC = 1, 1 << 16
_COMPONENT = 1
_PHASES = {"ATTITUDE": (0, 1), "HEARTBEAT": (0, 1), "SYS_STATUS": (1, 2),
           "RC_CHANNELS": (1, 4), "SERVO_OUTPUT_RAW": (3, 4)}


@dataclass
class Snapshot:
    """The state one message reports. Angles in Q2.14 and rates in Q3.12 words; ``state``
    "disarmed", "armed" or "failsafe"; ``sticks`` the receiver's five widths and ``esc`` the
    four ESC pulses' widths, in clock cycles; ``counters`` the GX1's checksum, framing,
    timeout and overrun counts; ``raw`` the GX1's nine raw words (magnetometer,
    accelerometer, rate, as 16-bit words)."""
    roll: int = 0
    pitch: int = 0
    yaw: int = 0
    rates: tuple = (0, 0, 0)
    state: str = "disarmed"
    initialising: bool = True
    sensor_ok: bool = False
    receiver_ok: bool = False
    sticks: tuple = (0, 0, 0, 0, 0)
    esc: tuple = (0, 0, 0, 0)
    counters: tuple = (0, 0, 0, 0)
    drop_rate: int = 0
    raw: tuple = (0,) * 9


def crc16(data, crc=0xffff):
    """CRC-16/MCRF4XX (MAVLink's X.25 checksum) of ``data``, from ``crc``."""
    for byte in data:
        tmp = (byte ^ crc) & 0xff
        tmp = (tmp ^ (tmp << 4)) & 0xff
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xffff
    return crc


def float32(word, frac_bits):
    """A fixed-point word as the float32 MAVLink carries (exact for 16-bit words)."""
    value = word / (1 << frac_bits)
    assert struct.unpack("<f", struct.pack("<f", value))[0] == value
    return value


def microseconds(cycles, clk_freq):
    """``cycles`` of ``clk_freq`` Hz in whole microseconds, to nearest, ties up."""
    return math.floor(Fraction(cycles * 10**6, clk_freq) + Fraction(1, 2))


def _signed16(word):
    word &= 0xffff
    return word - (1 << 16) if word >> 15 else word


def payload(name, snapshot, clk_freq, time_ms):
    """The full (untruncated) payload of message ``name`` for ``snapshot``, at the clock's
    ``time_ms`` milliseconds."""
    s = snapshot
    us = lambda cycles: microseconds(cycles, clk_freq)
    if name == "HEARTBEAT":
        status = ("critical" if s.state == "failsafe" else "active" if s.state == "armed"
                  else "boot" if s.initialising else "standby")
        mode = _MANUAL_STABILIZE | (_ARMED if s.state == "armed" else 0)
        values = (0, _QUADROTOR, _GENERIC, mode, _STATUS[status], 3)
    elif name == "SYS_STATUS":
        sensors = _GYRO | _RC
        health = (_GYRO if s.sensor_ok else 0) | (_RC if s.receiver_ok else 0)
        values = (sensors, sensors, health, 0, 0xffff, -1, s.drop_rate, 0, *s.counters, -1)
    elif name == "ATTITUDE":
        values = (time_ms, float32(s.roll, 14), float32(s.pitch, 14), float32(s.yaw, 14),
                  *(float32(r, 12) for r in s.rates))
    elif name == "RC_CHANNELS":
        values = (time_ms, *(us(w) for w in s.sticks), *[0] * 13, 5, 255)
    elif name == "SERVO_OUTPUT_RAW":
        values = ((time_ms * 1000) % (1 << 32), *(us(w) for w in s.esc), *[0] * 4, 0)
    elif name == "RAW_IMU":
        order = (3, 4, 5, 6, 7, 8, 0, 1, 2)        # acc, gyro, mag from the GX1's words
        values = ((time_ms * 1000) % (1 << 32), *(_signed16(s.raw[k]) for k in order))
    else:
        raise ValueError(f"message must be one of {', '.join(FORMATS)}, not {name!r}")
    return struct.pack(FORMATS[name], *values)


def frame(name, body, seq, system_id=1):
    """The MAVLink v2 frame of message ``name`` with the payload ``body``: trailing zeros
    dropped (the first byte kept), the checksum over the header after STX, the payload and
    CRC_EXTRA."""
    msg = MESSAGES[name]
    body = bytes(body).rstrip(b"\0") or bytes(body[:1])
    header = struct.pack("<BBBBBB", len(body), 0, 0, seq & 0xff, system_id, _COMPONENT)
    header += struct.pack("<I", msg.msgid)[:3]
    crc = crc16(bytes([msg.crc_extra]), crc16(header + body))
    return bytes([MAVLINK_STX]) + header + body + struct.pack("<H", crc)


def split_frames(data):
    """MAVLink v2 frames of a byte string, by their length bytes (no checks): a list of
    ``(offset, frame)``; bytes before an STX are skipped, a frame cut off at the end is
    left out."""
    out, k = [], 0
    while k < len(data):
        if data[k] != MAVLINK_STX:
            k += 1
            continue
        if k + 2 > len(data):
            break
        end = k + 12 + data[k + 1]
        if end > len(data):
            break
        out.append((k, bytes(data[k:end])))
        k = end
    return out


def uart_bytes(edges, divisor, cycles=None):
    """The 8N1 bytes of a serial line idling high, from its ``(cycle, level)`` changes,
    sampled mid-bit at ``divisor`` cycles a bit: ``[(cycle of the stop bit's middle,
    byte)]`` (a byte whose stop bit is low is kept; a line cut off mid-byte is not)."""
    edges = sorted(edges)
    levels = [level for _, level in edges]
    times = [c for c, _ in edges]

    def level(cycle):
        k = bisect.bisect_right(times, cycle) - 1
        return levels[k] if k >= 0 else 1

    out, k = [], 0
    while k < len(edges):
        start, value = edges[k]
        if value != 0:
            k += 1
            continue
        stop = start + divisor * 9 + divisor // 2
        if cycles is not None and stop >= cycles:
            break
        byte = sum(level(start + divisor * (b + 1) + divisor // 2) << b for b in range(8))
        out.append((stop, byte))
        k = bisect.bisect_right(times, stop)
    return out


def write_tlog(path, frames):
    """``frames`` ``[(microseconds, frame bytes)]`` as a ``.tlog``."""
    with open(path, "wb") as f:
        for us, data in frames:
            f.write(struct.pack(">Q", int(us)) + bytes(data))


def read_tlog(path):
    """The ``(microseconds, frame bytes)`` of a ``.tlog`` of whole v2 frames."""
    with open(path, "rb") as f:
        data = f.read()
    out, k = [], 0
    while k + 10 <= len(data):
        us = struct.unpack(">Q", data[k:k + 8])[0]
        end = k + 8 + 12 + data[k + 9]
        out.append((us, data[k + 8:end]))
        k = end
    return out


class TelemetryModel:
    """The downlink's scheduler in time, for a system of ``config``: :meth:`advance` runs
    it to a time with the snapshot it is given, :meth:`data_set` counts a sensor data set
    (RAW_IMU's decimation), and :attr:`frames` collects ``(end in microseconds, name,
    frame)``."""
    def __init__(self, config):
        self.config = c = config
        self.divisor = baud_divisor(c.clk_freq, c.telemetry_baud)
        self.byte_s = Fraction(10 * self.divisor, c.clk_freq)
        self.frames = []
        self.snapshot = Snapshot()
        self.due = set()
        self.free_at = Fraction(0)      # s, when the link is free
        self.ms = 0                     # the clock's milliseconds
        self.seq = 0
        self.packets = 0
        self.periods = {}
        for msg in TELEMETRY_MESSAGES:
            if msg.rate is not None:
                period = 1000 // getattr(c, msg.rate)
                num, den = _PHASES[msg.name]
                self.periods[msg.name] = (period, period * num // den)

    def _send(self, at):
        for msg in TELEMETRY_MESSAGES:          # the priority order
            if msg.name in self.due:
                self.due.discard(msg.name)
                body = payload(msg.name, self.snapshot, self.config.clk_freq, self.ms)
                data = frame(msg.name, body, self.seq, self.config.system_id)
                self.seq = (self.seq + 1) & 0xff
                self.free_at = at + len(data) * self.byte_s
                self.frames.append((int(self.free_at * 10**6), msg.name, data))
                return True
        return False

    def advance(self, t):
        """Run the schedule to ``t`` seconds with the current :attr:`snapshot`."""
        t = Fraction(t)
        while True:
            tick = Fraction(self.ms + 1, 1000)          # the next millisecond
            if self.due and self.free_at <= tick and self.free_at <= t:
                self._send(self.free_at)
                continue
            if tick > t:
                return
            for name, (period, phase) in self.periods.items():
                if self.ms % period == phase:
                    self.due.add(name)
            self.ms += 1
            if self.free_at < tick:
                self.free_at = tick

    def data_set(self, t):
        """A sensor data set at ``t`` s (its raw words in :attr:`snapshot`)."""
        self.advance(t)
        self.packets += 1
        if self.packets % self.config.raw_imu_decimation == 0:
            self.due.add("RAW_IMU")
            self.free_at = max(self.free_at, Fraction(t))


class FlightTelemetry:
    """The downlink of a simulated flight (:class:`sim.flight.Flight`'s ``telemetry``): the
    flight calls :meth:`sample` once per sample period with what the system shows, the
    model schedules the frames."""
    def __init__(self, config):
        self.config = c = config
        self.model = TelemetryModel(c)
        self.b = c.bias_bits
        self.count, self.sums = 0, [0, 0, 0]
        self.shift = c.rate_fixed.frac_bits - 12

    def _body(self, words):
        corrected = [(w << self.b) - s for w, s in zip(words, self.sums)]
        return tuple(max(-32768, min(32767, (v + (1 << (self.shift - 1))) >> self.shift))
                     for v in corrected)

    def sample(self, t, *, words, reply, state, init_done, sensor_ok, receiver_ok, sticks,
               esc, counts):
        """Sample period ``t`` s: the data set's rate ``words`` (``None`` in a silence) and
        the controller's ``reply``, the arming ``state`` and health, the receiver's
        ``sticks`` and the ``esc`` widths (s), the GX1's raw rate ``counts``."""
        c = self.config
        s = self.model.snapshot
        self.model.advance(t)
        s.state, s.initialising = state, not init_done
        s.sensor_ok, s.receiver_ok = sensor_ok, receiver_ok
        s.sticks = tuple(round(w * c.clk_freq) for w in sticks)
        s.esc = tuple(round(w * c.clk_freq) for w in esc)
        if words is None:
            return
        if self.count < 1 << self.b:
            self.sums = [a + w for a, w in zip(self.sums, words)]
            self.count += 1
        elif reply is not None:
            s.roll, s.pitch, s.yaw = reply[1]
            s.rates = self._body(words)
        s.raw = (0, 0, 0, 0, 0, 0, *(k & 0xffff for k in counts))
        self.model.data_set(t)

    def frames(self):
        """``[(microseconds, frame)]`` for :func:`write_tlog`."""
        return [(us, data) for us, _, data in self.model.frames]
