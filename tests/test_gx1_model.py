"""The GX1 packet encoder and reference parser, checked against hand-worked packets and the
paper's Table 2."""

import random
import struct

import pytest

from components import rejection
from gyrostab import cli
from sim.gx1 import Packet, ReferenceParser, checksum, decode_packet, encode_packet, table2
from hdl.params import PACKET_LEN, tick_scale
from vectors import random_packet


def test_encoding_by_hand():
    packet = Packet(0x03, (1, 2, 3), (4, 5, 6), (-1, -2, 0x7fff), 0xfffe)
    data = encode_packet(packet)
    # Checksum worked by hand: 3 + 1+2+3+4+5+6 + 0xffff + 0xfffe + 0x7fff + 0xfffe, mod 2**16.
    assert (3 + 21 + 0xffff + 0xfffe + 0x7fff + 0xfffe) % 65536 == 0x8012
    assert data == bytes([0x03, 0, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0, 6, 0xff, 0xff, 0xff, 0xfe,
                          0x7f, 0xff, 0xff, 0xfe, 0x80, 0x12])
    assert decode_packet(data) == packet


def test_round_trip_and_struct_checksum():
    rng = random.Random(3)
    for _ in range(2000):
        packet = random_packet(rng, header=rng.choice((1, 2, 3)))
        data = encode_packet(packet)
        assert len(data) == PACKET_LEN
        fields = struct.unpack(">B9hHH", data)
        assert fields[-1] == (fields[0] + sum(struct.unpack(">10H", data[1:21]))) % 65536
        assert decode_packet(data) == packet
        broken = bytearray(data)
        broken[rng.randrange(1, PACKET_LEN)] ^= 1 << rng.randrange(8)
        assert decode_packet(bytes(broken)) is None     # one flipped bit always shows


def test_parser_clean_stream():
    rng = random.Random(4)
    packets = [random_packet(rng) for _ in range(300)]
    parser = ReferenceParser()
    assert parser.feed_all(b"".join(map(encode_packet, packets))) == packets
    assert (parser.counts.good, parser.counts.checksum_errors, parser.counts.framing_errors,
            parser.counts.skipped) == (300, 0, 0, 0)


def test_parser_finds_a_good_packet_inside_a_bad_one():
    rng = random.Random(5)
    first, second = random_packet(rng), random_packet(rng)
    stream = encode_packet(first)[:10] + encode_packet(second)   # first is cut short
    parser = ReferenceParser()
    assert parser.feed_all(stream) == [second]
    assert parser.counts.good == 1
    assert parser.counts.checksum_errors >= 1


@pytest.mark.parametrize("fault", ["flip", "drop", "insert", "garbage", "frame"])
def test_parser_recovers_after_each_fault_kind(fault):
    rng = random.Random(fault)
    for _ in range(200):
        packets = [random_packet(rng) for _ in range(3)]
        data = [bytearray(encode_packet(p)) for p in packets]
        where = rng.randrange(PACKET_LEN)
        frame_errors = []
        if fault == "flip":
            data[1][where] ^= 1 << rng.randrange(8)
        elif fault == "drop":
            del data[1][where]
        elif fault == "insert":
            data[1].insert(where, rng.randrange(256))
        elif fault == "garbage":
            data[1][where:where] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
        else:
            frame_errors = [PACKET_LEN + where]
        parser = ReferenceParser()
        got = parser.feed_all(b"".join(data), frame_errors)
        # The packets either side of the fault always arrive; the damaged one never does,
        # except when the damage left it intact (an inserted byte after the checksum).
        assert got[0] == packets[0] and got[-1] == packets[2]
        assert all(p in packets for p in got)
        errors = parser.counts.checksum_errors + parser.counts.framing_errors
        if packets[1] not in got:
            assert errors + parser.counts.skipped >= 1
        if fault == "frame":
            assert parser.counts.framing_errors >= 1 and packets[1] not in got


def test_table2_is_the_papers():
    # Table 2, "Rounding Error in the Time Scale Factor": length, value (ms), error (%).
    paper = {8: (3.91, 30.21), 9: (3.91, 30.21), 10: (2.93, 2.34), 11: (2.93, 2.34),
             12: (2.93, 2.34), 13: (3.05, 1.73), 14: (2.99, 0.31), 15: (2.99, 0.31),
             16: (3.01, 0.20)}
    assert {b: (round(v, 2), round(e, 2)) for b, v, e in table2()} == paper
    q, value, error = tick_scale(10)
    assert (q, value) == (3, 3 / 1024) and abs(float(error) - 0.0234375) < 1e-12


def test_table2_command(capsys):
    assert cli.main(["table2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[2].split() == ["8", "3.91", "30.21"]
    assert lines[-1].split() == ["16", "3.01", "0.20"]


def test_errors():
    assert rejection(lambda: Packet(0x04)) == (
        ValueError, "header must be one of 0x01, 0x02, 0x03, not 4")
    assert rejection(lambda: Packet(rate=(0, 0, 40000))) == (
        ValueError, "rate must be 3 signed 16-bit integers, not (0, 0, 40000)")
    assert rejection(lambda: decode_packet(b"\x03" * 5)) == (
        ValueError, "data must be 23 bytes, not 5")
    assert rejection(lambda: tick_scale(0)) == (
        ValueError, "bits must be a positive integer, not 0")
    assert checksum(0x03, [0xffff, 1]) == 3
