"""The control design (``gyrostab study gains``): pick the control law's gains for the vehicle
model, round them to alpha x 2**beta, and measure what the rounding costs (paper, "Control
Loop": "Feedback gains and the lead compensator were initially selected to achieve desired
performance and then the values were adjusted to be of the form K = alpha x 2**beta ...
Performance with the new gains was then verified").

The roll axis linearised about the hover (pitch is the same; ``u`` the axis command as a
fraction of the ESC range, applied + on one motor and - on the opposite one)::

    phi / u = 2 l k_c e^(-s Td) / (J s^2 (tau s + 1))

with ``k_c`` the thrust slope at the hover, ``tau`` the motor lag, and ``Td`` the delay of
the 50 Hz ESC update (half its period, a zero-order hold) and the 333 Hz sampling (half of
3 ms). The design, in three steps:

1. rate feedback ``Kr`` sets the inner loop's crossover at ``rate_crossover``;
2. a lead ``K (1 + s / wz) / (1 + s / wp)`` with its zero and pole above the attitude
   crossover (``lead_zero``, ``lead_pole``: their phase lead props up the margin where the
   delay and the motor lag eat it, towards the rate crossover), and ``K`` for unit loop gain
   at ``crossover``. Below the lead the loop is about ``K / (Kr s)``: a slope of -1 through
   the crossover, so the crossover is well conditioned against rounding;
3. yaw rate feedback ``Ky`` for a yaw crossover ``yaw_crossover``
   (``r / u = 4 k_q k_c e^(-s Td) / (Jz s (tau s + 1))``).

The lead is discretised at the sensor rate by Tustin's rule, the gains are converted to the
raw fixed-point units of :mod:`sim.control` and rounded to alpha x 2**beta
(:func:`hdl.params.to_gain`), and the loop's crossover and phase margin are computed with the
exact and with the rounded gains.
"""

from dataclasses import dataclass
from fractions import Fraction
import math

import numpy as np

from hdl.params import (DEFAULT_SAMPLE_RATE, ControlGains, command_frac_bits, to_gain, TABLE1,
                        AidingGains, Gain, sigma)
from sim.vehicle import PAPER_CLASS


__all__ = ["DesignTargets", "Design", "design", "loop_margins", "yaw_margins", "main",
           "AidingDesign", "aiding_design"]


SAMPLE_RATE = float(DEFAULT_SAMPLE_RATE)       # Hz: the GX1's 333 Hz data sets
ANGLE_LSB = 2.0 ** -14            # rad: Q2.14
RATE_LSB = 2.0 ** -12             # rad/s: Q3.12


@dataclass(frozen=True)
class DesignTargets:
    """Crossover frequencies and the lead's zero and pole, in rad/s."""
    crossover: float = 4.0
    rate_crossover: float = 12.0
    yaw_crossover: float = 3.0
    lead_zero: float = 8.0
    lead_pole: float = 32.0


@dataclass(frozen=True)
class Design:
    """A design's physical gains, its raw gains before and after rounding, and the loop
    figures (``(crossover rad/s, phase margin deg)``) with the exact and the rounded gains."""
    physical: dict
    exact: dict
    gains: ControlGains
    margins_exact: tuple
    margins_rounded: tuple
    yaw_exact: tuple
    yaw_rounded: tuple


def _delay(vehicle_pwm_rate=50.0):
    return 0.5 / vehicle_pwm_rate + 0.5 / SAMPLE_RATE


def _roll_plant(vehicle, w):
    s = 1j * w
    jxx = vehicle.inertia[0]
    return (2 * vehicle.arm * vehicle.thrust_slope * np.exp(-s * _delay())
            / (jxx * s**2 * (vehicle.motor_tau * s + 1)))


def _yaw_plant(vehicle, w):
    s = 1j * w
    return (4 * vehicle.torque_ratio * vehicle.thrust_slope * np.exp(-s * _delay())
            / (vehicle.inertia[2] * s * (vehicle.motor_tau * s + 1)))


def _lead_response(K, L, Z, w):
    """The discrete lead ``v = v' - L v' + K (e - e') + Z e'`` at ``z = e^(jwT)``, per unit
    of e (physical units)."""
    zi = np.exp(-1j * w / SAMPLE_RATE)
    return (K * (1 - zi) + Z * zi) / (1 - (1 - L) * zi)


def _crossing(w, loop):
    """The first frequency where |loop| falls through 1, and the phase margin there, in
    degrees (the phase unwrapped from the lowest frequency, where these loops start between
    -90 and -180 degrees)."""
    mag = np.abs(loop)
    k = np.flatnonzero((mag[:-1] >= 1) & (mag[1:] < 1))
    if not len(k):
        return math.nan, math.nan
    k = k[0]
    # Interpolate on log |L| against log w.
    a, b = math.log(mag[k]), math.log(mag[k + 1])
    f = a / (a - b)
    wc = math.exp(math.log(w[k]) + f * (math.log(w[k + 1]) - math.log(w[k])))
    phase = np.degrees(np.unwrap(np.angle(loop)))
    margin = 180 + phase[k] + f * (phase[k + 1] - phase[k])
    return wc, float((margin + 180) % 360 - 180)


_W = np.logspace(-1, 2.5, 20000)


def loop_margins(vehicle, K, L, Z, Kr):
    """Crossover and phase margin of the attitude loop, broken at the attitude error, with
    the rate loop closed; gains in physical units (fraction of the ESC range per rad, per
    rad/s)."""
    plant = _roll_plant(vehicle, _W)
    inner = plant / (1 + Kr * 1j * _W * plant)
    return _crossing(_W, _lead_response(K, L, Z, _W) * inner)


def yaw_margins(vehicle, Ky):
    return _crossing(_W, Ky * _yaw_plant(vehicle, _W))


def design(vehicle=PAPER_CLASS, span=50_000, targets=DesignTargets()):
    """The design of the module docstring for ``vehicle`` and an ESC range of ``span``
    cycles."""
    t = targets
    a = 2 * vehicle.arm * vehicle.thrust_slope / vehicle.inertia[0]
    tau = vehicle.motor_tau
    # 1. |Kr a / (jw (jw tau + 1))| = 1 at the rate crossover.
    w = t.rate_crossover
    Kr = w * math.hypot(1, w * tau) / a
    # 2. The lead, its gain for |C G_inner| = 1 at the crossover.
    wz, wp = t.lead_zero, t.lead_pole
    T = 1 / SAMPLE_RATE
    cz, cp = 2 / (T * wz), 2 / (T * wp)
    z0, p0 = (cz - 1) / (cz + 1), (cp - 1) / (cp + 1)
    b0 = (cz + 1) / (cp + 1)                    # Tustin: C(z) = K b0 (1 - z0/z)/(1 - p0/z)
    w = np.array([t.crossover])
    plant = _roll_plant(vehicle, w)
    inner = plant / (1 + Kr * 1j * w * plant)
    K = 1 / abs(_lead_response(b0, 1 - p0, b0 * (1 - z0), w) * inner)[0] * b0
    L, Z = 1 - p0, K * (1 - z0)
    # 3. Yaw: |Ky 4 k_q k_c / (Jz jw (jw tau + 1))| = 1 at its crossover.
    w = t.yaw_crossover
    Ky = w * math.hypot(1, w * tau) * vehicle.inertia[2] / (
        4 * vehicle.torque_ratio * vehicle.thrust_slope)
    physical = {"lead_gain": K, "lead_zero": Z, "lead_pole": L, "rate": Kr, "yaw": Ky}
    # Raw units: the state in 2**-FR cycles, angles and rates in their LSBs.
    unit = span * 2 ** command_frac_bits(span)
    exact = {"lead_gain": K * unit * ANGLE_LSB, "lead_zero": Z * unit * ANGLE_LSB,
             "lead_pole": L, "rate": Kr * unit * RATE_LSB, "yaw": Ky * unit * RATE_LSB}
    gains = ControlGains(**{name: to_gain(Fraction(v)) for name, v in exact.items()})
    back = {name: float(g.value) / (exact[name] / physical[name])
            for name, g in gains.items()}
    return Design(
        physical=physical, exact=exact, gains=gains,
        margins_exact=loop_margins(vehicle, K, L, Z, Kr),
        margins_rounded=loop_margins(vehicle, back["lead_gain"], back["lead_pole"],
                                     back["lead_zero"], back["rate"]),
        yaw_exact=yaw_margins(vehicle, Ky), yaw_rounded=yaw_margins(vehicle, back["yaw"]))


def main(vehicle=PAPER_CLASS, span=50_000, targets=DesignTargets()):
    """The design's report, as lines of text."""
    d = design(vehicle, span, targets)
    lines = [f"vehicle: {vehicle}", f"targets: {targets}", "",
             "gain        physical         raw exact     alpha x 2**beta   rounding error"]
    units = {"lead_gain": "1/rad", "lead_zero": "1/rad", "lead_pole": "", "rate": "s/rad",
             "yaw": "s/rad"}
    for name, g in d.gains.items():
        exact = d.exact[name]
        lines.append(f"{name:10s}  {d.physical[name]:.5g} {units[name]:6s}  {exact:12.6g}  "
                     f"{g.alpha:3d} x 2**{g.beta:<4d}     {100 * (float(g.value) / exact - 1):+.2f} %")
    lines += ["", "loop          crossover (rad/s)   phase margin (deg)",
              f"attitude, exact     {d.margins_exact[0]:7.3f}        {d.margins_exact[1]:7.2f}",
              f"attitude, rounded   {d.margins_rounded[0]:7.3f}        {d.margins_rounded[1]:7.2f}",
              f"yaw, exact          {d.yaw_exact[0]:7.3f}        {d.yaw_exact[1]:7.2f}",
              f"yaw, rounded        {d.yaw_rounded[0]:7.3f}        {d.yaw_rounded[1]:7.2f}"]
    return lines


@dataclass(frozen=True)
class AidingDesign:
    """The accelerometer aiding's design: the crossover time constant ``tau`` (s), where the
    gyro's drift (eq. 13) and the accelerometer's tilt noise through the filter meet, both
    ``sigma_deg`` there; the exact ``kp``, ``ki`` and their :class:`AidingGains`."""
    tau: float
    sigma_deg: float
    kp: float
    ki: float
    gains: AidingGains


def aiding_design(noise_density, vibration_rms, zeta=0.7, gate=Gain(1, 1),
                  innovation=Gain(1, 6), sample_rate=SAMPLE_RATE):
    """The aiding's gains from Table 1 and the accelerometer: over a time constant ``tau`` the
    gyro-only attitude drifts by eq. 13's sigma(tau) (the worse of the x and y axes, which
    the aiding corrects), while the tilt the accelerometer gives, with white noise of
    ``noise_density`` (g/sqrt(Hz)) and vibration of ``vibration_rms`` (g, taken as white
    over the Nyquist band: the conservative case of an aliased rotor line), passes the
    filter's noise bandwidth ``1 / (4 tau)`` Hz; a g of error is a radian of tilt. ``tau``
    is where the two are equal; the second-order filter (error dynamics ``s**2 + kp s + ki``)
    has ``wn = 1 / tau``, ``kp = 2 zeta wn``, ``ki = wn**2``, rounded to alpha x 2**beta;
    ``gate`` is the acceleration gate's slope (2, the ArduIMU's), ``innovation`` the
    innovation gate's (64: at its floor from 7.0 degrees of disagreement, some 16 times
    ``sigma_deg``, and costing 3 % of the weight at three times it)."""
    density = math.hypot(noise_density, vibration_rms / math.sqrt(sample_rate / 2))

    def gap(tau):
        gyro = max(sigma(tau, TABLE1[a]) for a in "xy")
        accel = math.degrees(density * math.sqrt(1 / (4 * tau)))
        return gyro - accel

    lo, hi = 0.01, 1000.0                       # gap < 0 at lo, > 0 at hi: bisect in log
    for _ in range(100):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if gap(mid) < 0 else (lo, mid)
    tau = math.sqrt(lo * hi)
    wn = 1 / tau
    kp, ki = 2 * zeta * wn, wn * wn
    return AidingDesign(tau=tau, sigma_deg=max(sigma(tau, TABLE1[a]) for a in "xy"), kp=kp,
                        ki=ki, gains=AidingGains(kp=to_gain(Fraction(kp)),
                                                 ki=to_gain(Fraction(ki)), gate=gate,
                                                 innovation=innovation))
