"""The GX1 packet parser against the reference parser of :mod:`sim.gx1`, on clean streams in
pysim and on ~10^4 packets corrupted in every way the fault kinds allow in Verilator, on the
emitted Verilog (its first 200 packets in pysim too, which must agree transfer for transfer)."""

import random

import pytest

from components import elaborated, rejection
from gyrostab.verilated import VerilatedModel
from hdl.uart_gx1 import GX1PacketParser, GX1SensorInterface
from hdl.params import WORDS
from sim.gx1 import Packet, ReferenceParser, encode_packet, corrupt
from vectors import random_packet
from sim.pysim import simulate


COUNTERS = ("good", "checksum_errors", "framing_errors", "skipped")


def packets_of(words):
    """Word transfers ``(cycle, index, word)`` as packets (word lists)."""
    assert [i for _, i, _ in words] == list(range(WORDS)) * (len(words) // WORDS)
    return [[w for _, _, w in words[k:k + WORDS]] for k in range(0, len(words), WORDS)]


def run_parser(stream, frame_errors, *, ready_prob=1.0, seed=0, quiet=400, transfers=None):
    """Feed ``stream`` to the gateware, in pysim, until ``quiet`` cycles pass without output
    after its last byte; return its packets (as word lists) and counters (and, into the list
    ``transfers``, its word transfers ``(cycle, index, word)``)."""
    dut = GX1PacketParser()
    errors = set(frame_errors)
    rng = random.Random(seed)
    words, counts = [] if transfers is None else transfers, {}

    async def testbench(ctx):
        index, idle, offered, cycle = 0, 0, None, 0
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
                words.append((cycle, word_index, word))
            cycle += 1
        for name in COUNTERS:
            counts[name] = ctx.get(getattr(dut, name))

    simulate(dut, testbench)
    return packets_of(words), counts


def run_parser_verilated(stream, frame_errors, *, quiet=400, transfers=None):
    """:func:`run_parser` (always ready) on the emitted Verilog in Verilator: the stream fed
    byte by byte as the parser takes it, the same end."""
    dut = GX1PacketParser()
    model = VerilatedModel(dut)
    model.set(dut.o.ready, 1)
    log = model.record(dut.o)
    errors = set(frame_errors)
    model.feed(dut.i, [byte | (k in errors) << 8 for k, byte in enumerate(stream)])
    model.run(1 << 62, fed=True)
    start = model.cycle                 # the first cycle after the last byte was taken
    while True:
        model.run(start + quiet)
        if not log or log[-1][0] < start:
            break
        start = log[-1][0] + 1          # quiet cycles count from the last output on
    index, word = (dut.o.payload.shape()[name] for name in ("index", "word"))
    words = [] if transfers is None else transfers
    words += [(cycle, raw >> index.offset & (1 << index.width) - 1,
               raw >> word.offset & (1 << word.width) - 1) for cycle, raw in log]
    return packets_of(words), {name: model.get(getattr(dut, name)) for name in COUNTERS}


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


KINDS = ["flip", "drop", "insert", "garbage", "frame"]


def corrupted_stream(kind, pairs=2000):
    """``pairs`` clean packets each followed by one corrupted by ``kind``, and one more clean
    packet: ``(stream, frame_errors, clean, damaged)``."""
    rng = random.Random(kind)
    stream, frame_errors, clean, damaged = bytearray(), [], [], []
    for _ in range(pairs):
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
    return bytes(stream), frame_errors, clean, damaged


@pytest.mark.parametrize("kind", KINDS)
def test_corrupted_stream_begins_as_in_pysim(kind, verilator):
    """The first 200 packets of each stream below in pysim and in Verilator: the same word
    transfers at the same cycles, the same counters."""
    stream, frame_errors, _, _ = corrupted_stream(kind, pairs=100)
    runs = []
    for run in (run_parser, run_parser_verilated):
        transfers = []
        _, counts = run(stream, frame_errors, transfers=transfers)
        runs.append((transfers, counts))
    assert runs[0] == runs[1]
    assert runs[0][1]["good"] >= 100


@pytest.mark.parametrize("kind", KINDS)
def test_corrupted_packets_match_the_reference(kind, capsys, verilator):
    # 5 kinds x 2000: 10^4 corrupted packets, in Verilator.
    stream, frame_errors, clean, damaged = corrupted_stream(kind)
    got, counts = run_parser_verilated(stream, frame_errors)
    want, want_counts = reference(stream, frame_errors)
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
                # A set comes out with the ticks word (index 9) and only then.
                assert ctx.get(dut.o.valid) == (index == WORDS - 1)
                if index == WORDS - 1:
                    sample = ctx.get(dut.o.payload)
                    sets.append(([sample.rates[a] for a in range(3)], sample.dt))
                n += 1
                if n % gap_every == 0:
                    ctx.set(dut.i.valid, 0)
                    await ctx.tick()
                    assert ctx.get(dut.o.valid) == 0

    simulate(dut, testbench)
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
    dut = elaborated(GX1SensorInterface())
    assert dut.rate_gain == 17 and dut.rate_frac_bits == 16        # 17 x 2**-16 rad/s
    assert (dut.tick_scale, dut.time_scale_bits) == (3, 10)         # Table 2: 2.93 ms


def test_sensor_interface_parameters():
    assert rejection(lambda: GX1SensorInterface(rate_frac_bits=2)) == (
        ValueError, "gain_scale 8500 rounds to 0 with 2 fraction bits")
    assert rejection(lambda: GX1SensorInterface(time_scale_bits=0)) == (
        ValueError, "time_scale_bits must be an integer between 1 and 32, not 0")
