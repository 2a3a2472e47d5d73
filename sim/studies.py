"""The paper's design studies, one function each, with a table and a plot.

:func:`mantissa_study` is Fig. 7 ("Roll Angle Error with Varying Mantissa Length"): the attitude
core's bit-accurate model propagates a motion like the paper's data set (doublets, then a
three-axis oscillation) at 333 Hz, quantised like the GX1, for every mantissa length, and the
roll error is measured against the same first-order algorithm in float64 on the same inputs
(the arithmetic error the float format adds) and against the true attitude of the motion (the
error a user sees, dominated by the algorithm and the sensor for long mantissas).
"""

import csv
import os

import numpy as np

from hdl.formats import FloatFormat
from sim import attitude, fpmodel


__all__ = ["mantissa_study", "write_mantissa_study"]

_GAIN = 8500 / 32_768_000           # GX1 protocol: rad/s per count (GyroGainScale 8500)
_RATE_GAIN, _RATE_FRAC = 17, 16     # the sensor interface: counts x 17 x 2**-16 rad/s
_TICKS, _TIME_SCALE = 3, 10         # one 3 ms tick, held as 3 x 2**-10 s (Table 2, 10 bits)


def _profile(duration):
    f = float(attitude.DEFAULT_SAMPLE_RATE)
    n = int(round(duration * f))
    t = np.arange(1, n + 1) / f
    motion = attitude.fig7_motion()
    counts = np.clip(np.round(motion.body_rates(t) / _GAIN), -32768, 32767).astype(np.int64)
    return t, motion, counts * _RATE_GAIN, np.full(n, _TICKS, np.int64)


def mantissa_study(man_bits=range(10, 25, 2), *, exp_bits=6, duration=60.0):
    """Roll error of the core against mantissa length. Returns a dict: ``t`` (s),
    ``man_bits``, and per length ``arith`` and ``total`` roll errors over time (degrees),
    with the float64 algorithm's own error ``algorithm`` (degrees) for reference.

    Raises
    ------
    ValueError
        For a mantissa length or exponent width :class:`FloatFormat` rejects, or a duration
        not positive.
    """
    man_bits = list(man_bits)
    if not man_bits:
        raise ValueError("man_bits must name at least one mantissa length")
    formats = [FloatFormat(exp_bits, m) for m in man_bits]
    if not duration > 0:
        raise ValueError(f"duration must be positive, not {duration!r}")
    t, motion, rates, dt = _profile(duration)
    rate_fixed = attitude.corrected_format(21, _RATE_FRAC, 0)
    dt_fixed = attitude.dt_format(18, _TIME_SCALE)
    reference = attitude.reference_propagate(rates / 2**_RATE_FRAC
                                             * (dt / 2**_TIME_SCALE)[:, None])
    true_roll = motion.attitude(t)[:, 2, 1]
    result = {"t": t, "man_bits": man_bits, "arith": {}, "total": {},
              "algorithm": np.degrees(reference[:, 2, 1] - true_roll)}
    for m, fmt in zip(man_bits, formats):
        theta = attitude.increments(fmt, rate_fixed, dt_fixed, rates, dt)
        c = attitude.propagate(fmt, theta)
        roll = fpmodel.decode(fmt, c[:, attitude.EULER_INDEX["roll"]])
        result["arith"][m] = np.degrees(roll - reference[:, 2, 1])
        result["total"][m] = np.degrees(roll - true_roll)
    return result


def write_mantissa_study(result, out_dir):
    """Write ``mantissa.csv``, ``mantissa.md`` and ``mantissa.png`` into ``out_dir``; return
    the paths and the table rows ``(man_bits, max |arith|, rms arith, max |total|)``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(out_dir, exist_ok=True)
    rows = [(m, float(np.abs(result["arith"][m]).max()),
             float(np.sqrt(np.mean(result["arith"][m] ** 2))),
             float(np.abs(result["total"][m]).max())) for m in result["man_bits"]]
    csv_path = os.path.join(out_dir, "mantissa.csv")
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["man_bits", "max_abs_arith_roll_error_deg", "rms_arith_roll_error_deg",
                    "max_abs_total_roll_error_deg"])
        w.writerows(rows)
    md_path = os.path.join(out_dir, "mantissa.md")
    algorithm = float(np.abs(result["algorithm"]).max())
    with open(md_path, "w") as f:
        f.write("# Roll error against mantissa length (the paper's Fig. 7)\n\n"
                f"{len(result['t'])} updates at 333 Hz (doublets, then a three-axis "
                "oscillation), 6-bit exponent. *Arithmetic*: the float core against the same "
                "algorithm in float64 on the same inputs. *Total*: against the true attitude "
                f"(the float64 algorithm alone is off by up to {algorithm:.4f} deg: the "
                "first-order update and the 2.93 ms tick of Table 2).\n\n"
                "| mantissa bits | max arithmetic error (deg) | rms arithmetic error (deg) "
                "| max total error (deg) |\n|---:|---:|---:|---:|\n")
        for m, mx, rms, tot in rows:
            f.write(f"| {m} | {mx:.2e} | {rms:.2e} | {tot:.4f} |\n")
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5))
    for m in result["man_bits"]:
        left.plot(result["t"], result["arith"][m], lw=0.8, label=f"{m} bits")
    left.set(xlabel="time (s)", ylabel="roll error (deg)",
             title="Roll angle error with varying mantissa length")
    left.legend(fontsize="small", ncol=2)
    bits = [r[0] for r in rows]
    right.semilogy(bits, [r[1] for r in rows], "o-", label="max |arithmetic error|")
    right.semilogy(bits, [r[2] for r in rows], "s-", label="rms arithmetic error")
    right.semilogy(bits, [r[3] for r in rows], "^-", label="max |total error|")
    right.axvline(18, color="grey", ls=":", label="the paper's 18 bits")
    right.set(xlabel="mantissa bits", ylabel="roll error (deg)", title="Error against length")
    right.legend(fontsize="small")
    fig.tight_layout()
    png_path = os.path.join(out_dir, "mantissa.png")
    fig.savefig(png_path, dpi=120)
    plt.close(fig)
    return [csv_path, md_path, png_path], rows
