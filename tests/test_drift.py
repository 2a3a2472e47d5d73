"""Eq. 13 and the stick scale against hand-worked values from Tables 1 and 2."""

import math

import numpy as np
import pytest

from sim.drift import sigma
from hdl.params import TABLE1, NoiseCoefficients, stick_scale


# Table 2, 10 bits: 0.003 s x 1024 = 3.072 rounds to 3, i.e. 2.9296875 ms, 2.34375 % short.
S_R_10 = (0.003 - 3 / 1024) / 0.003


def test_sigma_is_eq_13():
    t = np.array([0.0, 60.0, 300.0, 3600.0])
    x = TABLE1["x"]
    want = [(x.arw * math.sqrt(s / 3600) + x.bi * s / 3600) * (1 + S_R_10) for s in t]
    assert np.allclose(sigma(t, x), want, rtol=1e-12, atol=0)
    # An hour: A + B degrees, scaled.
    assert sigma(3600.0, x) == pytest.approx((3.1 + 61.0) * (1 + S_R_10), rel=1e-12)
    # 16 bits: 0.003 x 65536 = 196.608 -> 197, 0.2 % long (Table 2's last row).
    s16 = (197 / 65536 - 0.003) / 0.003
    assert sigma(3600.0, x, time_scale_bits=16) == pytest.approx((3.1 + 61.0) * (1 + s16))


def test_stick_scale_of_five_minutes_is_the_papers_13_degrees():
    s = stick_scale(300)
    x = TABLE1["x"]
    assert s == pytest.approx(2 * (x.arw * math.sqrt(1 / 12) + x.bi / 12) * (1 + S_R_10))
    assert 12.0 <= s <= 13.0                # Fig. 6: +-13 degrees covers five minutes
    assert stick_scale(300, ("y",)) < s     # the x gyro drifts more: it sets the scale
    assert stick_scale(600) > 1.9 * s       # bias instability dominates: nearly linear


@pytest.mark.parametrize("args, kwargs, error", [
    ((0,), {}, (ValueError, "duration must be positive, not 0")),
    (("5 min",), {}, (TypeError, "duration must be a number of seconds, not '5 min'")),
    ((300, ("w",)), {}, (ValueError, "axes must be a non-empty selection of x, y, z, not "
                                     "('w',)")),
    ((300,), {"k": 0}, (ValueError, "k must be positive, not 0")),
    ((300,), {"time_scale_bits": 0}, (ValueError, "bits must be a positive integer, not 0")),
])
def test_stick_scale_rejects(args, kwargs, error):
    with pytest.raises(error[0]) as info:
        stick_scale(*args, **kwargs)
    assert str(info.value) == error[1]


def test_sigma_rejects_negative_time():
    with pytest.raises(ValueError, match="t must not be negative, not -1.0"):
        sigma([1.0, -1.0], NoiseCoefficients(1, 1))
