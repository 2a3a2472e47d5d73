"""A flight's log (:func:`sim.flight.fly`): saving it, its summary and its plots.

The summary:

* ``hover_error_deg``: the RMS of the true roll and pitch over the hover before the first
  stick input (from 2 s after the throttle is up);
* ``step``: for the first roll or pitch step, on the estimated angle the loop controls (the
  true one differs by the estimation error): the 10-90 % rise time, the overshoot (% of the
  step) and the 5 % settling time;
* ``drift_deg``: the estimated minus the true roll and pitch at the end, beside eq. 13's
  one sigma for the time since the initialisation (which assumes a long initialisation)
  and the noise model's exact one for this initialisation's length
  (:meth:`sim.gyronoise.GyroNoise.angle_sigma`);
* ``trim_deg``: the largest stick the pilot held against the drift, and the stick scale;
* ``failsafe_at``: when the outputs went to failsafe, and ``esc_after_failsafe_ms``, the
  widths that followed.
"""

import json

import numpy as np

from sim.drift import sigma
from hdl.params import TABLE1
from sim.gyronoise import GyroNoise


__all__ = ["save", "summarise", "plot", "plot_commands", "finish_plot"]


def save(log, path):
    """The log as NPZ: time, true and estimated attitude (rad), body rates, sticks and ESC
    widths (s), arming state, motor commands (cycles; -1 before the first)."""
    motors = np.array([m if m is not None else (-1,) * 4 for m in log["motors"]], np.int64)
    np.savez_compressed(path, t=log["t"], true=log["true"], estimated=log["estimated"],
                        rates=log["rates"], sticks=log["sticks"], esc=log["esc"],
                        state=log["state"], motors=motors, saturated=log["saturated"])


def _step_response(t, y, t0, amount):
    """Rise time (10-90 %), overshoot (%) and 5 % settling time of ``y`` after a step of
    ``amount`` at ``t0``; ``None`` for what the run is too short to show."""
    after = t >= t0
    tt, yy = t[after] - t0, (y[after] - y[after][0]) / amount
    def first(cond):
        idx = np.flatnonzero(cond)
        return float(tt[idx[0]]) if idx.size else None
    t10, t90 = first(yy >= 0.1), first(yy >= 0.9)
    rise = t90 - t10 if t10 is not None and t90 is not None else None
    overshoot = max(0.0, float(yy.max() - 1) * 100)
    outside = np.flatnonzero(np.abs(yy - 1) > 0.05)
    settle = float(tt[outside[-1] + 1]) if outside.size and outside[-1] + 1 < len(tt) else (
        0.0 if not outside.size else None)
    return {"rise_s": rise, "overshoot_pct": overshoot, "settling_s": settle}


def _noise(scenario):
    return GyroNoise([TABLE1[a].arw for a in "xyz"], [TABLE1[a].bi for a in "xyz"],
                     sample_rate=scenario["sample_rate"])


def summarise(log, scenario):
    t = log["t"]
    true, est = np.degrees(log["true"]), np.degrees(log["estimated"])
    state = log["state"]
    armed = np.flatnonzero(state == "armed")
    out = {"name": scenario.get("name", "?"), "duration_s": float(t[-1])}
    ready = scenario["ready"]
    up = scenario["arm_at"] + 0.5 + scenario.get("throttle_ramp", 1.0) + 2.0
    sticks = scenario["sticks"]
    first_stick = min((s.at for s in sticks), default=t[-1])
    hover = (t >= up) & (t < first_stick) & (state == "armed")
    if hover.any():
        out["hover_error_deg"] = float(np.sqrt(np.mean(true[hover, :2] ** 2)))
    steps = [s for s in sticks if s.kind == "step" and s.axis in ("roll", "pitch")]
    if steps:
        s = steps[0]
        axis = ("roll", "pitch").index(s.axis)
        out["step"] = {"axis": s.axis, "amount_deg": s.amount,
                       **_step_response(t, est[:, axis], s.at, s.amount)}
    out["drift_deg"] = {"roll": float(est[-1, 0] - true[-1, 0]),
                        "pitch": float(est[-1, 1] - true[-1, 1])}
    elapsed = max(float(t[-1]) - ready, 0.0)
    out["eq13_sigma_deg"] = {a: float(sigma(np.array([elapsed]), TABLE1[x])[0])
                             for a, x in (("roll", "x"), ("pitch", "y"))}
    noise = _noise(scenario)
    exact = np.degrees(noise.angle_sigma([max(1, round(elapsed * scenario["sample_rate"]))],
                                         scenario["init_samples"]))[0]
    out["noise_sigma_deg"] = {"roll": float(exact[0]), "pitch": float(exact[1])}
    widths = log["sticks"]
    deflection = ((widths[armed, :2] - scenario["stick_centre"]) / scenario["stick_half"]
                  if armed.size else np.zeros((1, 2)))
    scale = scenario.get("scale_deg")
    out["trim_deg"] = {"largest": float(np.abs(deflection).max() * scale) if scale else None,
                       "stick_scale": scale}
    failsafe = np.flatnonzero(state == "failsafe")
    if failsafe.size:
        k = failsafe[0]
        out["failsafe_at"] = float(t[k])
        later = log["esc"][k + int(0.03 / (t[1] - t[0])):]     # after the next ESC period
        out["esc_after_failsafe_ms"] = sorted({round(float(w) * 1e3, 6)
                                               for w in np.ravel(later)})
    out["saturated_updates"] = int(np.sum(log["saturated"]))
    return out


def plot(log, scenario, path):
    """Attitude true and estimated; the estimation error with eq. 13's 2-sigma envelope; the
    sticks; the ESC widths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = log["t"]
    true, est = np.degrees(log["true"]), np.degrees(log["estimated"])
    fig, ax = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
    for k, (name, colour) in enumerate((("roll", "C0"), ("pitch", "C1"))):
        ax[0].plot(t, true[:, k], colour, label=f"{name}, true")
        ax[0].plot(t, est[:, k], colour, ls="--", label=f"{name}, estimated")
        ax[1].plot(t, est[:, k] - true[:, k], colour, label=f"{name} error")
    ready = scenario["ready"]
    after = t > ready
    env = 2 * sigma(t[after] - ready, TABLE1["x"])
    ax[1].plot(t[after], env, "k:", label="eq. 13, 2 sigma (x gyro)")
    ax[1].plot(t[after], -env, "k:")
    n = np.unique(np.linspace(1, after.sum(), 60).astype(int))
    exact = 2 * np.degrees(_noise(scenario).angle_sigma(n, scenario["init_samples"])[:, 0])
    ax[1].plot(ready + n / scenario["sample_rate"], exact, "k--", lw=0.8,
               label="noise model, 2 sigma (x gyro, this initialisation)")
    ax[1].plot(ready + n / scenario["sample_rate"], -exact, "k--", lw=0.8)
    plot_commands(ax[2], ax[3], t, log)
    finish_plot(fig, ax, ("attitude (deg)", "estimated - true (deg)"), "time (s)",
                f"gyrostab fly {scenario.get('name', '')}", path)


def plot_commands(sticks, escs, t, log):
    """The flight plot's lower panels, on the axes ``sticks`` and ``escs``: the receiver's
    pulse widths and the ESC widths, in ms."""
    for k, name in enumerate(("roll", "pitch", "throttle", "yaw", "arm")):
        sticks.plot(t, log["sticks"][:, k] * 1e3, label=name)
    for k, name in enumerate(("front", "right", "back", "left")):
        escs.plot(t, log["esc"][:, k] * 1e3, label=name)


def finish_plot(fig, ax, upper_labels, xlabel, title, path):
    """Label the flight plot's four panels (the two upper ones ``upper_labels``, then sticks
    and ESC pulses), title it and write it to ``path``."""
    import matplotlib.pyplot as plt
    for a, label in zip(ax, (*upper_labels, "sticks (ms)", "ESC pulses (ms)")):
        a.set_ylabel(label)
        a.grid(True, alpha=0.3)
        a.legend(loc="upper left", fontsize=8)
    ax[-1].set_xlabel(xlabel)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def to_json(summary, path):
    with open(path, "w") as f:
        json.dump(summary, f, indent=2)
        f.write("\n")


def describe(summary):
    """The summary as lines of text."""
    lines = [f"flight {summary['name']}: {summary['duration_s']:.1f} s"]
    if "hover_error_deg" in summary:
        lines.append(f"  hover: RMS roll/pitch {summary['hover_error_deg']:.3f} deg")
    if "step" in summary:
        s = summary["step"]
        fmt = lambda v, unit: "n/a" if v is None else f"{v:.2f} {unit}"
        lines.append(f"  {s['amount_deg']:g} deg {s['axis']} step (estimated angle): rise "
                     f"{fmt(s['rise_s'], 's')}, overshoot {s['overshoot_pct']:.1f} %, "
                     f"settling (5 %) {fmt(s['settling_s'], 's')}")
    d, e, x = summary["drift_deg"], summary["eq13_sigma_deg"], summary["noise_sigma_deg"]
    lines.append(f"  drift at the end: roll {d['roll']:+.3f}, pitch {d['pitch']:+.3f} deg "
                 f"(one sigma: eq. 13 {e['roll']:.3f}, {e['pitch']:.3f}; the noise model "
                 f"with this initialisation {x['roll']:.3f}, {x['pitch']:.3f})")
    trim = summary["trim_deg"]
    if trim["largest"] is not None:
        lines.append(f"  largest roll/pitch stick held: {trim['largest']:.2f} deg of the "
                     f"{trim['stick_scale']:.2f} deg scale")
    if "failsafe_at" in summary:
        lines.append(f"  failsafe at {summary['failsafe_at']:.3f} s; ESC widths after it: "
                     f"{summary['esc_after_failsafe_ms']} ms")
    lines.append(f"  updates with a saturated command: {summary['saturated_updates']}")
    return lines
