"""The GX1 packet parser in pysim against the reference parser of :mod:`sim.gx1`, on clean
streams and on ~10^4 packets corrupted in every way the fault kinds allow."""

import random

import pytest
from amaranth.sim import Simulator

from components import rejection
from hdl.uart_gx1 import GX1PacketParser, GX1SensorInterface
from hdl.params import WORDS
from sim.gx1 import Packet, ReferenceParser, encode_packet, corrupt
from vectors import random_packet


def run_parser(stream, frame_errors, *, ready_prob=1.0, seed=0, quiet=400):
    """Feed ``stream`` to the gateware; return its packets (as word lists) and counters."""
    dut = GX1PacketParser()
    errors = set(frame_errors)
    rng = random.Random(seed)
    words, counts = [], {}

    async def testbench(ctx):
        index, idle, offered = 0, 0, None
        always_ready = ready_prob >= 1
        ctx.set(dut.o.ready, 1)
        while idle < quiet:
            if index != offered:            # drive only on change: pysim time is per call
                offered = index
                if index < len(stream):
                    ctx.set(dut.i.valid, 1)
                    ctx.set(dut.i.payload.as_value(), stream[index] | (index in errors) << 8)
                else:
                    ctx.set(dut.i.valid, 0)
            if not always_ready:
                ctx.set(dut.o.ready, rng.random() < ready_prob)
            _, _, i_ready, o_valid, o_ready, word, word_index = await ctx.tick().sample(
                dut.i.ready, dut.o.valid, dut.o.ready, dut.o.payload.word, dut.o.payload.index)
            idle = idle + 1 if index >= len(stream) and not o_valid else 0
            if index < len(stream) and i_ready:
                index += 1
            if o_valid and o_ready:
                words.append((word_index, word))
        for name in ("good", "checksum_errors", "framing_errors", "skipped"):
            counts[name] = ctx.get(getattr(dut, name))

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(testbench)
    sim.run()
    assert [i for i, _ in words] == list(range(WORDS)) * (len(words) // WORDS)
    return [[w for _, w in words[k:k + WORDS]] for k in range(0, len(words), WORDS)], counts


def reference(stream, frame_errors):
    parser = ReferenceParser()
    packets = parser.feed_all(stream, frame_errors)
    return [p.words for p in packets], vars(parser.counts)


def test_clean_stream_with_backpressure():
    rng = random.Random(1)
    packets = [random_packet(rng) for _ in range(150)]
    stream = b"\x55\x03\x00" + b"".join(map(encode_packet, packets))   # junk in front
    got, counts = run_parser(stream, [], ready_prob=0.3, seed=2)
    assert got == [p.words for p in packets]
    assert (got, counts) == reference(stream, [])
    assert counts["good"] == 150 and counts["checksum_errors"] + counts["skipped"] >= 1


@pytest.mark.parametrize("kind", ["flip", "drop", "insert", "garbage", "frame"])
def test_corrupted_packets_match_the_reference(kind, capsys):
    rng = random.Random(kind)
    stream, frame_errors, clean, damaged = bytearray(), [], [], []
    for _ in range(2000):                   # 5 kinds x 2000: 10^4 corrupted packets
        good = random_packet(rng)
        clean.append(good.words)
        stream += encode_packet(good)
        bad = random_packet(rng)
        damaged.append(bad.words)
        wire = corrupt(rng, encode_packet(bad), kind)
        frame_errors += [len(stream) + k for k, (_, error) in enumerate(wire) if error]
        stream += bytes(byte for byte, _ in wire)
    last = random_packet(rng)               # one more clean packet closes the stream
    clean.append(last.words)
    stream += encode_packet(last)
    got, counts = run_parser(bytes(stream), frame_errors)
    want, want_counts = reference(bytes(stream), frame_errors)
    assert got == want and counts == want_counts
    # A damaged packet may still arrive whole (junk inserted before its header); anything
    # else accepted is a false candidate whose checksum matched by chance. Only such a false
    # accept can swallow the bytes of a clean packet.
    intact = [w for w in got if w in damaged]
    false = [w for w in got if w not in damaged and w not in clean]
    missing = sum(1 for w in clean if w not in got)
    assert missing <= 2 * len(false)
    if kind in ("flip", "drop", "frame"):
        assert not intact                   # these faults always break the packet
    with capsys.disabled():
        print(f"\n[{kind}] 2000 corrupted packets: {counts}; arrived intact: {len(intact)}; "
              f"accepted with a valid checksum by chance: {len(false)}; clean packets lost: "
              f"{missing}")


def test_parameters():
    assert rejection(lambda: GX1PacketParser(0x10)) == (
        ValueError, "header must be one of 0x01, 0x02, 0x03, not 16")
    assert rejection(lambda: GX1PacketParser(depth=48)) == (
        ValueError, "depth must be a power of two, not 48")
    assert rejection(lambda: GX1PacketParser(depth=16)) == (
        ValueError, "depth must be an integer between 32 and 65536, not 16")


def run_interface(dut, packets, gap_every=3):
    """Feed the words of ``packets`` (with idle cycles between some); return, per ``new``
    pulse, the rates and dt the interface showed."""
    sets = []

    async def testbench(ctx):
        n = 0
        for words in packets:
            for index, word in enumerate(words):
                ctx.set(dut.i.valid, 1)
                ctx.set(dut.i.payload.word, word)
                ctx.set(dut.i.payload.index, index)
                await ctx.tick()
                # ``new`` rises with the ticks word (index 9) and only then.
                assert ctx.get(dut.new) == (index == WORDS - 1)
                if index == WORDS - 1:
                    sets.append(([ctx.get(dut.rates[a]) for a in range(3)], ctx.get(dut.dt)))
                n += 1
                if n % gap_every == 0:
                    ctx.set(dut.i.valid, 0)
                    await ctx.tick()
                    assert ctx.get(dut.new) == 0

    sim = Simulator(dut)
    sim.add_clock(1e-6)
    sim.add_testbench(testbench)
    sim.run()
    return sets


@pytest.mark.parametrize("kwargs", [{}, {"gain_scale": 10000, "time_scale_bits": 14},
                                    {"rate_frac_bits": 20, "tick_period": "0.0065536"}])
def test_sensor_interface_conversions(kwargs):
    from fractions import Fraction
    dut = GX1SensorInterface(**kwargs)
    rng = random.Random(str(kwargs))
    packets = [random_packet(rng) for _ in range(40)]
    packets[5] = Packet(0x03, rate=(-32768, 32767, 0), ticks=65534)    # extremes, then wrap
    packets[6] = Packet(0x03, rate=(1, -1, 2), ticks=3)
    sets = run_interface(dut, [p.words for p in packets])
    gain = Fraction(kwargs.get("gain_scale", 8500), 32_768_000)        # GX1 protocol
    period = Fraction(kwargs.get("tick_period", "0.003"))
    rate_lsb = Fraction(1, 1 << dut.rate_frac_bits)
    dt_lsb = Fraction(1, 1 << dut.time_scale_bits)
    for k, (p, (rates, dt)) in enumerate(zip(packets, sets)):
        # Rates: exact here, since these gain scales are k x 2**-f for a small integer k.
        assert [r * rate_lsb for r in rates] == [raw * gain for raw in p.rate]
        if k == 0:
            assert dt == 0                          # no previous set after reset
        else:
            delta = (p.ticks - packets[k - 1].ticks) % 65536
            # dt carries the tick period rounded to time_scale_bits (Table 2): within half
            # an LSB per tick of the exact delta x period.
            assert abs(dt * dt_lsb - delta * period) <= delta * dt_lsb / 2
            assert dt == delta * dut.tick_scale
    assert sets[6][1] == 5 * dut.tick_scale     # 65534 -> 3 wraps round: 5 ticks


def test_sensor_interface_defaults_are_the_papers():
    dut = GX1SensorInterface()
    assert dut.rate_gain == 17 and dut.rate_frac_bits == 16        # 17 x 2**-16 rad/s
    assert (dut.tick_scale, dut.time_scale_bits) == (3, 10)         # Table 2: 2.93 ms


def test_sensor_interface_parameters():
    assert rejection(lambda: GX1SensorInterface(rate_frac_bits=2)) == (
        ValueError, "gain_scale 8500 rounds to 0 with 2 fraction bits")
    assert rejection(lambda: GX1SensorInterface(time_scale_bits=0)) == (
        ValueError, "time_scale_bits must be an integer between 1 and 32, not 0")
