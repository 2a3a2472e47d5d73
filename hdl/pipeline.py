"""Control shared by the gateware: the pipelined units' valid/ready, saturating counters."""

from amaranth.hdl import Signal


__all__ = ["stall_pipeline", "saturating_increment"]


def stall_pipeline(m, sink, source, latency):
    """Valid/ready control of a ``latency``-stage pipeline that stalls as a whole.

    Returns ``advance``: the stage registers must load only while it is asserted.
    """
    advance = Signal()
    valid = [Signal(name=f"valid_{k}") for k in range(latency)]
    m.d.comb += [
        advance.eq(~source.valid | source.ready),
        sink.ready.eq(advance),
        source.valid.eq(valid[-1]),
    ]
    with m.If(advance):
        m.d.sync += valid[0].eq(sink.valid)
        m.d.sync += [valid[k].eq(valid[k - 1]) for k in range(1, latency)]
    return advance


def saturating_increment(m, counter):
    """Count ``counter`` up by one, stopping at its maximum. The carry out of the increment
    tells the maximum (free on a carry chain, where an all-ones test would take LUTs)."""
    incremented = counter + 1
    with m.If(~incremented[-1]):
        m.d.sync += counter.eq(incremented)
