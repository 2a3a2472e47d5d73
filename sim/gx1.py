"""The Microstrain 3DM-GX1's data packets: an encoder and a reference (golden) stream parser.

Layout of the 23-byte vector packets (3DM-GX1 Data Communications Protocol v3.1, commands
0x01 raw sensor bits, 0x02 gyro-stabilised vectors, 0x03 instantaneous vectors; public drivers
agree on it): the header byte (the command), nine big-endian signed 16-bit words
(magnetometer X, Y, Z; accelerometer X, Y, Z; angular rate X, Y, Z), a 16-bit timer-tick word,
and a 16-bit checksum equal to the header byte plus the ten 16-bit words, modulo 2**16.

:class:`ReferenceParser` is the behaviour the gateware parser must reproduce byte for byte: it
looks for the header, takes the 23 bytes from there, and accepts them if none had a framing
error and the checksum matches. Otherwise it counts the rejection and resumes the search at
the byte after the rejected header, so that a good packet starting inside a bad one is found.
The encoder and the parser are written from the protocol, not from the gateware.

This module grows into the sensor emulator of the GX1 issue (command handshake, streaming
from a rate source, fault injection); so far it holds the packet level.
"""

from collections import deque
from dataclasses import dataclass, field

# Protocol constants and the conversion constants (generator parameters) live with the gateware.
from hdl.uart_gx1 import (PACKET_LEN, VECTOR_COMMANDS, INSTANTANEOUS_VECTORS, check_header,
                          DEFAULT_TICK_PERIOD, DEFAULT_GYRO_GAIN_SCALE, tick_scale, rate_scale)


__all__ = ["PACKET_LEN", "VECTOR_COMMANDS", "INSTANTANEOUS_VECTORS", "Packet", "checksum",
           "encode_packet", "decode_packet", "ParserCounts", "ReferenceParser",
           "DEFAULT_TICK_PERIOD", "tick_scale", "table2", "DEFAULT_GYRO_GAIN_SCALE",
           "rate_scale"]


def _check_words(name, words, count, signed):
    lo, hi = (-(1 << 15), (1 << 15) - 1) if signed else (0, (1 << 16) - 1)
    if len(words) != count or not all(isinstance(w, int) and lo <= w <= hi for w in words):
        kind = "signed" if signed else "unsigned"
        raise ValueError(f"{name} must be {count} {kind} 16-bit integers, not {words!r}")


@dataclass(frozen=True)
class Packet:
    """One vector packet's fields, as raw counts."""
    header: int = INSTANTANEOUS_VECTORS
    mag: tuple = (0, 0, 0)
    accel: tuple = (0, 0, 0)
    rate: tuple = (0, 0, 0)
    ticks: int = 0

    def __post_init__(self):
        check_header(self.header)
        for name in ("mag", "accel", "rate"):
            _check_words(name, tuple(getattr(self, name)), 3, signed=True)
        _check_words("ticks", (self.ticks,), 1, signed=False)

    @property
    def words(self):
        """The ten 16-bit words after the header, as unsigned integers."""
        return [w & 0xffff for w in (*self.mag, *self.accel, *self.rate)] + [self.ticks]


def checksum(header, words):
    """The packet checksum: header byte plus the ten words, modulo 2**16."""
    return (header + sum(words)) & 0xffff


def encode_packet(packet):
    """The 23 bytes of ``packet`` on the wire."""
    body = bytes([packet.header])
    for w in packet.words + [checksum(packet.header, packet.words)]:
        body += w.to_bytes(2, "big")
    return body


def _signed(w):
    return w - (1 << 16) if w & 0x8000 else w


def decode_packet(data):
    """The :class:`Packet` in 23 bytes, or None if the checksum fails.

    Raises
    ------
    ValueError
        If ``data`` is not 23 bytes long or its header is not a vector command.
    """
    if len(data) != PACKET_LEN:
        raise ValueError(f"data must be {PACKET_LEN} bytes, not {len(data)}")
    words = [int.from_bytes(data[k:k + 2], "big") for k in range(1, PACKET_LEN, 2)]
    if checksum(data[0], words[:10]) != words[10]:
        return None
    w = [_signed(x) for x in words[:9]]
    return Packet(data[0], tuple(w[0:3]), tuple(w[3:6]), tuple(w[6:9]), words[9])


@dataclass
class ParserCounts:
    """What :class:`ReferenceParser` has seen."""
    good: int = 0               # packets accepted
    checksum_errors: int = 0    # candidates (a header and 22 bytes) with a wrong checksum
    framing_errors: int = 0     # candidates holding a byte with a framing error
    skipped: int = 0            # bytes dropped while searching for a header


@dataclass
class ReferenceParser:
    """Streaming packet parser with resynchronisation (the gateware's golden model).

    Parameters
    ----------
    header : int
        The header byte to search for (the command sent to the sensor).
    """
    header: int = INSTANTANEOUS_VECTORS
    counts: ParserCounts = field(default_factory=ParserCounts)

    def __post_init__(self):
        check_header(self.header)
        self._window = deque()          # (byte, frame_error), from a header on

    def feed(self, byte, frame_error=False):
        """Take one received byte; return the packets it completes (a list of 0 or 1)."""
        self._window.append((byte, bool(frame_error)))
        out = []
        while True:
            while self._window and self._window[0][0] != self.header:
                self._window.popleft()
                self.counts.skipped += 1
            if len(self._window) < PACKET_LEN:
                return out
            candidate = [self._window[k] for k in range(PACKET_LEN)]
            data = bytes(b for b, _ in candidate)
            if any(err for _, err in candidate):
                self.counts.framing_errors += 1
            elif (packet := decode_packet(data)) is None:
                self.counts.checksum_errors += 1
            else:
                self.counts.good += 1
                for _ in range(PACKET_LEN):
                    self._window.popleft()
                out.append(packet)
                continue
            self._window.popleft()          # reject the header only; search on after it

    def feed_all(self, data, frame_errors=()):
        """Feed a byte string (``frame_errors``: indices of bytes with a framing error)."""
        errors = set(frame_errors)
        out = []
        for k, b in enumerate(data):
            out += self.feed(b, k in errors)
        return out


def table2(bit_range=range(8, 17), tick_period=DEFAULT_TICK_PERIOD):
    """Rows of the paper's Table 2: ``(bits, value in ms, error in %)`` per word length."""
    return [(bits, float(value) * 1000, float(error) * 100)
            for bits in bit_range for _, value, error in [tick_scale(bits, tick_period)]]
