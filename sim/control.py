"""Bit-accurate model of the control law and the motor mixer (paper, "Control Loop"), written
from the equations in exact integer arithmetic; hdl/control.py is checked against it.

Per sensor update, for roll (pitch is identical with theta and q; "with symmetry the feedback
loops for the roll channel are identical to that for the pitch channel")::

    phi_c = sat(rnd(G (clamp(w, c - h, c + h) - c)))                 stick command
    e[k] = phi_c - phi                                               attitude error
    v[k] = sat(rnd(v[k-1] - P v[k-1] + K (e[k] - e[k-1]) + Z e[k-1]))   lead compensator
    u    = sat(rnd(v[k] - Kr p))                                     minus rate feedback

The lead C(z) = K (1 - z0 / z) / (1 - p0 / z) is written with P = 1 - p0 and Z = K (1 - z0):
its pole and zero sit close to 1 at 333 Hz, so P and Z, not p0 and z0, are what rounding to
alpha x 2**beta must keep accurate.

and for yaw, rate feedback on the pilot's yaw-rate command, ``u_y = sat(rnd(Ky (r_c - r)))``.
The pilot's commands come from the receiver's pulse widths ``w`` in clock cycles
(:class:`hdl.params.StickMapping`): centre ``c`` = 1.5 ms, full deflection ``h`` = 0.5 ms to
+-S degrees (roll and pitch, ``G``; S from the drift budget, :func:`hdl.params.stick_scale`) or
to +-the largest yaw rate (``Gy``); the throttle is ``clamp(w, low, low + span) - low``, 1-2 ms
to the whole ESC range.
The mixer of the "+" configuration (x along the front arm, y along the right arm, z down)::

    front = T + u_pitch + u_yaw      right = T - u_roll - u_yaw
    back  = T - u_pitch + u_yaw      left  = T + u_roll - u_yaw

each ``clamp(rnd(...), 0, span)``. Every gain is ``alpha * 2**beta``
(:class:`hdl.params.Gain`), a ratio of raw fixed-point units: angles in 2**-14 rad (Q2.14),
rates in 2**-12 rad/s (Q3.12), the lead state and the axis commands in 2**-FR PWM cycles with
``FR = 17 - bits_for(span)``, so that their range, +-2**17, covers a full command twice; the
throttle and the motors in PWM cycles, 0 to ``span`` (the ESC outputs' variable part). ``rnd``
rounds half up (floor(x + 1/2)) and ``sat`` saturates to 18-bit signed; nothing wraps.
"""

from hdl.params import ControlGains, StickMapping, STATE_BITS, command_frac_bits


__all__ = ["ControlModel"]


class _Sum:
    """``rnd(sum(gain_i x_i))``, rounded half up, exactly, in integers: the gains
    ``alpha 2**beta`` brought to one shift, so that the sum is one integer."""
    def __init__(self, *gains):
        self.shift = max(0, max(-beta for _, beta in gains))
        self.coefficients = [alpha << (beta + self.shift) for alpha, beta in gains]
        self.half = 1 << (self.shift - 1) if self.shift else 0

    def __call__(self, *xs):
        total = sum(c * x for c, x in zip(self.coefficients, xs))
        return (total + self.half) >> self.shift


def _gain(g):
    return g.alpha, g.beta


class ControlModel:
    """The control law and mixer with their state (the lead compensators' last state and
    error), one :meth:`step` per sensor update."""

    def __init__(self, gains, sticks, span):
        if not isinstance(gains, ControlGains):
            raise TypeError(f"gains must be ControlGains, not {gains!r}")
        if not isinstance(sticks, StickMapping):
            raise TypeError(f"sticks must be a StickMapping, not {sticks!r}")
        self.gains, self.sticks = gains, sticks
        self.span = span
        self.frac_bits = command_frac_bits(span)
        self.limit = (1 << (STATE_BITS - 1)) - 1
        one, g = (1, 0), gains
        # v - P v + K (e - e') + Z e';  v - Kr p;  Ky (r_c - r);  the sticks' gains;
        # throttle + (a + b) 2**-FR.
        self._lead = _Sum(one, _gain(g.lead_pole), _gain(g.lead_gain), _gain(g.lead_zero))
        self._rate = _Sum(one, _gain(g.rate))
        self._yaw = _Sum(_gain(g.yaw))
        self._angle_stick, self._yaw_stick = _Sum(_gain(sticks.angle)), _Sum(_gain(sticks.yaw))
        self._mix = _Sum((1, -self.frac_bits))
        self.reset()

    def reset(self):
        self.v = [0, 0]             # roll, pitch lead states
        self.e = [0, 0]             # and their last errors

    def _sat(self, x):
        """Saturate to 18-bit signed; whether it had to."""
        clipped = max(-self.limit - 1, min(self.limit, x))
        return clipped, clipped != x

    def commands(self, sticks):
        """The pilot's commands ``(roll, pitch, yaw_rate, throttle)`` (Q2.14, Q2.14, Q3.12,
        cycles) from the receiver widths ``(roll, pitch, throttle, yaw)`` in cycles."""
        m = self.sticks
        w_roll, w_pitch, w_throttle, w_yaw = sticks

        def deflection(w):
            return max(m.centre - m.half, min(m.centre + m.half, w)) - m.centre

        return (self._sat(self._angle_stick(deflection(w_roll)))[0],
                self._sat(self._angle_stick(deflection(w_pitch)))[0],
                self._sat(self._yaw_stick(deflection(w_yaw)))[0],
                max(m.low, min(m.low + self.span, w_throttle)) - m.low)

    def step(self, *, roll, pitch, p, q, r, sticks, clear=False):
        """One update from raw integers (angles Q2.14, rates Q3.12, receiver widths
        ``(roll, pitch, throttle, yaw)`` in cycles); returns ``(motors, axes, saturated)``:
        the four motor commands in cycles (front, right, back, left), the axis commands
        (u_roll, u_pitch, u_yaw) and whether anything was saturated or limited. ``clear``
        zeroes the lead states first (while disarmed)."""
        if clear:
            self.reset()
        roll_cmd, pitch_cmd, yaw_rate_cmd, throttle = self.commands(sticks)
        saturated = False
        u = []
        for axis, (angle, command, rate) in enumerate([(roll, roll_cmd, p),
                                                       (pitch, pitch_cmd, q)]):
            e, v, e_prev = command - angle, self.v[axis], self.e[axis]
            v, s1 = self._sat(self._lead(v, -v, e - e_prev, e_prev))
            out, s2 = self._sat(self._rate(v, -rate))
            self.v[axis], self.e[axis] = v, e
            u.append(out)
            saturated |= s1 | s2
        u_yaw, s3 = self._sat(self._yaw(yaw_rate_cmd - r))
        saturated |= s3
        u_roll, u_pitch = u
        scale = 1 << self.frac_bits
        mix = [(u_pitch, u_yaw), (-u_roll, -u_yaw), (-u_pitch, u_yaw), (u_roll, -u_yaw)]
        motors = []
        for a, b in mix:
            m = self._mix(throttle * scale + a + b)
            clamped = max(0, min(self.span, m))
            saturated |= clamped != m
            motors.append(clamped)
        return motors, (u_roll, u_pitch, u_yaw), saturated
