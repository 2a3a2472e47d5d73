"""The Allan variance analysis (sim/allan.py) against allantools and hand-worked values, and
the gyro noise simulator (sim/gyronoise.py): a 6.7 h synthetic log from Table 1 gives A and B
back through the extraction."""

import math

import allantools
import numpy as np
import pytest

from sim.allan import (DEG_HR_PER_RAD_S, allan_deviation, noise_coefficients,
                       percent_error)
from hdl.params import TABLE1, COUNT
from sim.gyronoise import GyroNoise


@pytest.mark.parametrize("overlapping", [False, True])
def test_allan_deviation_is_allantools(overlapping):
    """Eq. 1 (non-overlapping) is allantools' adev of frequency data, and the overlapping
    variant its oadev, to rounding, on white noise plus a random walk, two axes."""
    rng = np.random.default_rng(0)
    n = 30_000
    x = np.stack([rng.normal(size=n) + np.cumsum(rng.normal(size=n)) * 0.01,
                  rng.normal(3, 2, size=n)], -1)
    curve = allan_deviation(x, 100.0, overlapping=overlapping)
    reference = allantools.oadev if overlapping else allantools.adev
    for axis in range(2):
        taus, ad, _, _ = reference(x[:, axis], rate=100.0, data_type="freq", taus=curve.tau)
        assert np.allclose(taus, curve.tau)
        assert np.allclose(ad, curve.adev[:, axis], rtol=1e-12, atol=0)
    assert np.array_equal(curve.intervals, n // np.round(curve.tau * 100).astype(int))


def test_percent_error_is_eq_2():
    # K = 51 intervals: 100 / sqrt(100) = 10 % (the paper: "less than ten percent error").
    assert percent_error([51, 2, 201]) == pytest.approx([10.0, 100 / math.sqrt(2), 5.0])
    with pytest.raises(ValueError, match="intervals must be at least 2, not 1"):
        percent_error([1])


def test_white_noise_gives_its_random_walk():
    """White rate noise of density N: adev = N / sqrt(tau) everywhere, A = N / 60 in the
    paper's units, and the curve has no flat region."""
    rng = np.random.default_rng(1)
    f, a = 100.0, 3.0                              # deg/sqrt(hr)
    density = a * math.pi / 180 / 60                # rad/s/sqrt(Hz)
    x = rng.normal(0, density * math.sqrt(f), 200_000)
    curve = allan_deviation(x, f)
    est = noise_coefficients(curve)
    assert est.arw[0] == pytest.approx(a, rel=0.02)
    assert est.arw_region[0].start == pytest.approx(0.01)
    # Where K is large, adev follows N / sqrt(tau) to within 4 times eq. 2's error.
    want = density / np.sqrt(curve.tau)
    err = np.abs(curve.adev[:, 0] / want - 1) * 100
    assert np.all(err[curve.error < 5] < 4 * curve.error[curve.error < 5])


def test_synthetic_table1_log_gives_back_a_and_b():
    """6.7 h at 333 Hz, three axes, quantised to GX1 counts, with Table 1's coefficients and a
    bias: A and B come back within 10 % (the required bound) by the extraction."""
    axes = "xyz"
    noise = GyroNoise([TABLE1[a].arw for a in axes], [TABLE1[a].bi for a in axes],
                      bias=[0.012, -0.021, 0.004], seed=7)
    n = int(6.7 * 3600 * 1000 / 3)
    counts = noise.counts(n)
    assert counts.dtype == np.int64 and counts.shape == (n, 3)
    curve = allan_deviation(counts * COUNT, 1000 / 3)
    est = noise_coefficients(curve)
    for k, axis in enumerate(axes):
        assert est.arw[k] == pytest.approx(TABLE1[axis].arw, rel=0.10)
        assert est.bi[k] == pytest.approx(TABLE1[axis].bi, rel=0.10)
        print(f"\n[allan] {axis}: A {est.arw[k]:.3f} (set {TABLE1[axis].arw}), "
              f"B {est.bi[k]:.1f} (set {TABLE1[axis].bi}) deg/hr, flat region "
              f"{est.bi_region[k].start:.0f}-{est.bi_region[k].stop:.0f} s")
    # The model's own curve is what the log shows, within eq. 2's error (3 sigma).
    model = noise.allan(curve.tau) * DEG_HR_PER_RAD_S
    ok = curve.error < 10
    assert np.all(np.abs(curve.adev[ok] * DEG_HR_PER_RAD_S / model[ok] - 1) * 100
                  < 3 * curve.error[ok, None] + 1)


def test_rejects():
    with pytest.raises(ValueError, match=r"rates must hold at least 18 samples per axis, not "
                                         r"shape \(5,\)"):
        allan_deviation(np.zeros(5), 100.0)
    with pytest.raises(ValueError, match="sample_rate must be positive, not 0"):
        allan_deviation(np.zeros(100), 0)
    with pytest.raises(ValueError, match="arw and bi must be positive"):
        GyroNoise([1.0], [-2.0])
    with pytest.raises(ValueError, match="no -1/2 slope region"):
        noise_coefficients(allan_deviation(np.cumsum(np.ones(1000)), 10.0))
