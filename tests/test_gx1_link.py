"""The whole sensor link (UART, continuous-mode handshake, parser, sensor interface) with the
GX1 emulator of :mod:`sim.gx1` on its pins (harness: :mod:`linkrun`): the short runs in pysim
and in Verilator on the emitted Verilog, which must agree in what they delivered and in
everything the emulator did; the 10 s acceptance run in Verilator, its first 0.25 s in both,
which must agree in every output at every cycle.

The emulator logs every segment it put on the wire; what the gateware's parser must have seen
is derived from that log alone (the bytes of the packets sent between a reply and the next
silence), and :class:`sim.gx1.ReferenceParser` decides what the gateware must have delivered
and counted.
"""

from collections import Counter
from fractions import Fraction


from components import rejection
from hdl.uart_gx1 import GX1Link, GX1Protocol
from linkrun import (BAUD, CLK, run_link, run_link_verilated, parser_input, streamed_packets,
                     check_sets, random_rates)
from sim.gx1 import (GX1Emulator, FaultInjector, FAULT_KINDS, ReferenceParser,
                     continuous_command, encode_reply)
from sim.pysim import simulate


def emulator_state(emulator):
    return (emulator.log, emulator.commands, emulator.stray_bytes, emulator.rx_edges)


def run_both(make, seconds, outputs=False):
    """``make() -> (dut, emulator)`` run for ``seconds`` in pysim and in Verilator: the two
    agree in what the harness saw and in everything the emulator did (on the cycle), and with
    ``outputs`` in every output port at every cycle. Returns pysim's dut, run and emulator."""
    dut, emulator = make()
    run = run_link(dut, emulator, seconds, outputs=outputs)
    v_dut, v_emulator = make()
    v_run = run_link_verilated(v_dut, v_emulator, seconds, outputs=outputs)
    assert vars(v_run) == vars(run)
    assert emulator_state(v_emulator) == emulator_state(emulator)
    return dut, run, emulator


def test_handshake_then_every_packet_at_333_hz(verilator):
    dut, run, emulator = run_both(lambda: (GX1Link(CLK, BAUD), GX1Emulator(
        CLK, BAUD, rate_source=random_rates(1), accel=(-120, 77, 8190), mag=(3000, -2999, 1))),
        0.2)
    # One command, exactly the continuous-mode bytes, and nothing else on the gateware's TX.
    assert emulator.commands == [(0x03, 0, False)] and emulator.stray_bytes == 0
    assert [s.kind for s in emulator.log[:2]] == ["reply", "packet"]
    sent = emulator.packets
    assert len(sent) >= 60                      # 0.2 s at 333 Hz, back to back with the reply
    # Every field of every packet arrives unchanged, in order.
    assert run.packets == [s.packet.words for s in sent]
    assert run.counters == {"good": len(run.packets), "checksum_errors": 0,
                            "framing_errors": 0, "skipped": 0, "timeouts": 0, "overruns": 0,
                            "streaming": 1, "sensor_fault": 0}
    assert all(s.packet.ticks == (sent[0].packet.ticks + k) % 65536 for k, s in enumerate(sent))
    check_sets(dut, run)


def test_silence_raises_sensor_fault_and_the_command_is_resent(verilator):
    # Packet 20 is replaced by 0.2 s of silence (4 timeouts); the sensor hears nothing then.
    def make():
        return GX1Link(CLK, BAUD), GX1Emulator(
            CLK, BAUD, rate_source=random_rates(2),
            faults=FaultInjector(0, script={20: "silence"}, silence=Fraction(1, 5)))
    # pysim and Verilator agree up to the stream resumed after the silence (0.35 s); the
    # whole run in Verilator.
    _, _, prefix = run_both(make, 0.35)
    assert [s.kind for s in prefix.log].count("reply") == 2 and prefix.log[-1].kind == "packet"
    dut, emulator = make()
    run = run_link_verilated(dut, emulator, 0.6)
    kinds = [s.kind for s in emulator.log]
    silence = kinds.index("silence")
    assert silence == 21 and kinds[:silence] == ["reply"] + ["packet"] * 20
    # The command was re-sent at every timeout: those during the silence went unheard, the
    # first one after it was answered, and streaming resumed.
    heard = [c for c in emulator.commands if not c[2]]
    ignored = [c for c in emulator.commands if c[2]]
    assert len(ignored) >= 3 and all(pos == silence + 1 for _, pos, _ in ignored)
    assert len(heard) == 2 and heard[1][1] > silence + 1
    assert kinds[heard[1][1]] == "reply"
    assert run.counters["timeouts"] == len(emulator.commands) - 1
    # sensor_fault rose during the silence and fell with the first packet after the reply.
    assert run.fault_changes == [(1, silence + 1), (0, heard[1][1] + 2)]
    assert run.counters["sensor_fault"] == 0 and run.counters["streaming"] == 1
    # Packets sent after the silence and before the reply were discarded, as designed; all
    # the others arrived.
    streamed = [s.packet.words for s in emulator.log[1:silence]] + [
        s.packet.words for s in emulator.log[heard[1][1] + 1:]]
    assert run.packets == streamed
    check_sets(dut, run)


def test_sensor_without_reply():
    # A sensor that streams without replying: the gateware waits for the reply, re-sending
    # at every timeout, and never streams...
    dut = GX1Link(CLK, BAUD)
    emulator = GX1Emulator(CLK, BAUD, reply=False)
    run = run_link(dut, emulator, 0.18)
    assert len(emulator.commands) == 4 and run.counters["timeouts"] == 3
    assert run.packets == [] and run.counters["sensor_fault"] == 1
    assert run.counters["streaming"] == 0
    # ... unless told not to expect one.
    dut = GX1Link(CLK, BAUD, expect_reply=False)
    emulator = GX1Emulator(CLK, BAUD, reply=False)
    run = run_link(dut, emulator, 0.1)
    assert len(emulator.commands) == 1 and run.counters["timeouts"] == 0
    assert run.packets == [s.packet.words for s in emulator.packets]
    assert len(run.packets) >= 25


def ten_second_link():
    # 5 % of the packets hit by a byte-level fault, and two silences of three timeouts each.
    faults = FaultInjector(0.05, FAULT_KINDS[:-1], seed=10, silence=Fraction(3, 20),
                           script={1000: "silence", 2200: "silence"})
    return (GX1Link(CLK, BAUD),
            GX1Emulator(CLK, BAUD, rate_source=random_rates(3), faults=faults))


def test_ten_second_run_begins_as_in_pysim(verilator):
    """The first 0.25 s of the acceptance run below (84 packets, three of them faulty) in
    pysim and in Verilator: the same at every cycle."""
    _, run, emulator = run_both(ten_second_link, 0.25, outputs=True)
    assert len(emulator.packets) > 80 and sum(s.fault is not None for s in emulator.log) >= 3


def test_ten_seconds_at_333_hz_with_faults(capsys, verilator):
    """The acceptance run, in Verilator: 10 s of stream with every fault kind injected;
    every packet and every error accounted for against the emulator's log."""
    dut, emulator = ten_second_link()
    run = run_link_verilated(dut, emulator, 10.0)

    # Every command after the first answers a timeout caused by a silence.
    log = emulator.log
    for _, pos, _ in emulator.commands[1:]:
        last_reply = max(k for k in range(pos) if log[k].kind == "reply")
        assert any(s.kind == "silence" for s in log[last_reply:pos])
    assert run.counters["timeouts"] == len(emulator.commands) - 1
    assert run.counters["overruns"] == 0 and emulator.stray_bytes == 0

    # What the parser saw follows from the log; the reference parser decides the rest.
    data, errors = parser_input(emulator)
    reference = ReferenceParser()
    want = [p.words for p in reference.feed_all(data, errors)]
    assert run.packets == want
    counts = {k: run.counters[k] for k in ("good", "checksum_errors", "framing_errors",
                                           "skipped")}
    assert counts == vars(reference.counts)
    check_sets(dut, run)

    # Clean packets sent while streaming all arrive, but for those whose bytes a false
    # accept (a wrong packet with a checksum valid by chance) swallowed.
    streamed = streamed_packets(emulator)
    clean = [s.packet.words for s in streamed if s.fault is None]
    damaged = [s.packet.words for s in streamed if s.fault is not None]
    false = [w for w in run.packets if w not in clean and w not in damaged]
    missing = [w for w in clean if w not in run.packets]
    assert len(missing) <= 2 * len(false)
    intact = [w for w in run.packets if w in damaged]
    faults_seen = Counter(s.fault for s in log if s.fault)
    with capsys.disabled():
        print(f"\n[10 s link] {len(emulator.packets)} packets sent, faults {dict(faults_seen)}; "
              f"counters {run.counters}; damaged but intact: {len(intact)}; accepted with a "
              f"valid checksum by chance: {len(false)}; clean packets lost: {len(missing)}")


def run_protocol(dut, received):
    """Feed ``received`` ([(byte, frame_error), ...]) to a GX1Protocol whose command goes out
    at once; return the bytes it passed on, and the input index at which it began streaming."""
    passed, began = [], []

    async def testbench(ctx):
        ctx.set(dut.tx.ready, 1)
        ctx.set(dut.o.ready, 1)
        sent = []
        while len(sent) < 3:
            _, _, valid, byte = await ctx.tick().sample(dut.tx.valid, dut.tx.payload)
            if valid:
                sent.append(byte)
        assert bytes(sent) == continuous_command(0x03)
        for index, (byte, frame_error) in enumerate(received):
            ctx.set(dut.i.valid, 1)
            ctx.set(dut.i.payload, {"data": byte, "frame_error": frame_error})
            if ctx.get(dut.streaming) and not began:
                began.append(index)
            _, _, o_valid, o_payload = await ctx.tick().sample(dut.o.valid, dut.o.payload)
            if o_valid:
                passed.append((o_payload.data, o_payload.frame_error))
        ctx.set(dut.i.valid, 0)

    simulate(dut, testbench)
    return passed, began


def test_protocol_takes_only_a_valid_reply():
    good = encode_reply(0x03, 0xbeef)
    bad_sum = good[:-1] + bytes([good[-1] ^ 1])
    other_command = encode_reply(0x02, 0xbeef)
    noise = [(b, False) for b in b"\x10\x10\x00" + bad_sum + other_command + b"\x10\x00"]
    # Framing errors inside and on the last byte.
    framed = [(b, k == 4) for k, b in enumerate(good)] + [(b, k == 6) for k, b in enumerate(good)]
    after = [(0x03, False), (0x55, True), (0x10, False)]
    received = noise + framed + [(b, False) for b in good] + after
    passed, began = run_protocol(GX1Protocol(0x03, timeout=1000), received)
    # Streaming begins with the byte after the one good reply, and passes everything on.
    assert began == [len(received) - len(after)]
    assert passed == after


def test_reply_and_command_bytes():
    # GX1 protocol: 0x10, the confirming 0x00, the command; the reply echoes it.
    assert continuous_command(0x03) == bytes([0x10, 0x00, 0x03])
    reply = encode_reply(0x03, 0x1234)
    assert reply == bytes([0x10, 0x00, 0x03, 0x12, 0x34, 0x12, 0x10 + 0x03 + 0x34])
    assert len(reply) == 7


def test_parameters():
    assert rejection(lambda: GX1Link(CLK, BAUD, timeout=0.002)) == (
        ValueError, "timeout must be at least 0.00286 s (the command, the reply and a packet "
                    "at 115200 baud), not 0.002")
    assert rejection(lambda: GX1Link(CLK, BAUD, timeout="1")) == (
        TypeError, "timeout must be a number of seconds, not '1'")
    assert rejection(lambda: GX1Link(4 * BAUD, BAUD)) == (
        ValueError, "clk_freq / baud must be at least 5 to sample reliably, not 460800 / "
                    "115200 = 4")
    assert rejection(lambda: GX1Protocol(0x04, timeout=100)) == (
        ValueError, "header must be one of 0x01, 0x02, 0x03, not 4")
    assert rejection(lambda: GX1Protocol(timeout=100, expect_reply=1)) == (
        TypeError, "expect_reply must be a bool, not 1")
    assert rejection(lambda: FaultInjector(1.5)) == (
        ValueError, "probability must be between 0 and 1, not 1.5")
    assert rejection(lambda: FaultInjector(kinds=("flip", "melt"))) == (
        ValueError, "kinds must be some of flip, drop, insert, garbage, frame, silence, not "
                    "('flip', 'melt')")
    assert rejection(lambda: GX1Emulator(3 * BAUD, BAUD)) == (
        ValueError, "clk_freq / baud must be at least 4 cycles per bit, not 3")
