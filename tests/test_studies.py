"""The mantissa study (the paper's Fig. 7 over an ensemble of motions) on short runs, against
the golden model and float64, and its command."""

import csv
import json
import statistics

import numpy as np
import pytest

from gyrostab import cli
from hdl.formats import FixedFormat, FloatFormat
from kit import TICK, sensor_rates
from sim import attitude, fpmodel
from sim.studies import MANTISSA_ERRORS, mantissa_study, write_mantissa_study


@pytest.fixture(scope="module")
def short():
    # Three motions through their doublets (which end by 22 s).
    return mantissa_study([10, 14, 18, 22], duration=25.0, motions=3, seed=4)


def test_longer_mantissas_err_less_until_the_algorithm_dominates(short):
    e = short["errors"]
    assert e["roll_matrix"].shape == (4, 3)
    for q in ("roll_matrix", "pitch_matrix"):
        # Every motion errs less with every two more bits... (the doublets move every axis).
        assert np.all(np.diff(e[q], axis=0) < 0) and np.all(e[q] > 0)
    half_lsb = np.degrees(2**-15)
    for a in ("roll", "pitch"):
        # The Q2.14 output adds at most its rounding to the matrix's error, and the total error
        # is the float64 algorithm's to within the arithmetic's (triangle inequalities).
        assert np.all(np.abs(e[f"{a}_output"] - e[f"{a}_matrix"]) <= half_lsb + 1e-12)
        assert np.all(np.abs(e[f"{a}_total"] - short["algorithm"][a]) <= e[f"{a}_matrix"]
                      + 1e-12)
    # Against the true attitude, 18 and 22 bits are alike: the first-order algorithm and the
    # rounded tick period (Table 2) dominate there.
    assert np.all(np.abs(e["roll_total"][2] - e["roll_total"][3])
                  < 0.05 * short["algorithm"]["roll"])


def test_study_errors_are_the_golden_model_against_float64():
    # Two motions' first 6 s (a roll doublet, a pitch doublet) at 14 bits again, on the numpy
    # model (sim.attitude on sim.fpmodel, both runs at once) instead of the compiled twin the
    # study runs, with the test kit's sensor words.
    study = mantissa_study([14], duration=6.0, motions=2, seed=3)
    fmt, angle = FloatFormat(6, 14), FixedFormat(2, 14)
    motions = attitude.fig7_ensemble(2, seed=3)
    f = float(attitude.DEFAULT_SAMPLE_RATE)
    t = np.arange(1, int(6.0 * f) + 1) / f
    rates = np.stack([sensor_rates(m.body_rates(t)) for m in motions], 1)     # (n, 2, 3)
    dt = np.full(len(t), TICK, np.int64)
    theta = attitude.increments(fmt, attitude.corrected_format(21, 16, 0),
                                attitude.dt_format(18, 10), rates, dt[:, None])
    c = attitude.propagate(fmt, theta)
    angles = attitude.euler(fmt, angle, c)
    true = np.stack([m.attitude(t) for m in motions], 1)
    for k in range(2):
        ref = attitude.reference_propagate(rates[:, k] / 2**16 * (dt / 2**10)[:, None])
        roll = fpmodel.decode(fmt, c[:, k, 7])
        want = {"roll_matrix": np.abs(roll - ref[:, 2, 1]).max(),
                "pitch_matrix": np.abs(-fpmodel.decode(fmt, c[:, k, 6]) + ref[:, 2, 0]).max(),
                "roll_output": np.abs(angles[:, k, 0] / 2**14 - ref[:, 2, 1]).max(),
                "pitch_output": np.abs(angles[:, k, 1] / 2**14 + ref[:, 2, 0]).max(),
                "roll_total": np.abs(roll - true[:, k, 2, 1]).max()}
        assert want[("roll_matrix", "pitch_matrix")[k]] > 0          # the motion has begun
        for q, value in want.items():
            assert study["errors"][q][0, k] == pytest.approx(np.degrees(value), rel=1e-12), q
        assert study["algorithm"]["roll"][k] == pytest.approx(
            np.degrees(np.abs(ref[:, 2, 1] - true[:, k, 2, 1]).max()), rel=1e-12)
        if k == 0:
            assert study["example"][14] == pytest.approx(np.degrees(roll - ref[:, 2, 1]),
                                                         abs=1e-12)


def test_the_files_give_the_ensemble_figures(short, tmp_path):
    paths, (stats, algorithm) = write_mantissa_study(short, str(tmp_path))
    assert [p.rsplit("/", 1)[1] for p in paths] == ["mantissa.csv", "mantissa.json",
                                                     "mantissa.md", "mantissa.png"]
    with open(paths[0]) as f:
        table = list(csv.DictReader(f))
    assert [int(r["man_bits"]) for r in table] == [10, 14, 18, 22]
    for j, row in enumerate(table):
        for q in MANTISSA_ERRORS:
            runs = short["errors"][q][j].tolist()
            assert float(row[f"{q}_median_deg"]) == pytest.approx(statistics.median(runs),
                                                                  rel=1e-5)
            assert float(row[f"{q}_max_deg"]) == pytest.approx(max(runs), rel=1e-5)
            p5, p95 = (np.percentile(runs, p) for p in (5, 95))
            assert float(row[f"{q}_p5_deg"]) == pytest.approx(p5, rel=1e-5)
            assert float(row[f"{q}_p95_deg"]) == pytest.approx(p95, rel=1e-5)
            assert min(runs) <= p5 <= statistics.median(runs) <= p95 <= max(runs)
    with open(paths[1]) as f:
        doc = json.load(f)
    assert (doc["motions"], doc["seed"], doc["duration_s"]) == (3, 4, 25.0)
    assert doc["per_run_deg"]["pitch_output"] == short["errors"]["pitch_output"].tolist()
    assert doc["errors_deg"]["roll_matrix"]["max"] == stats["roll_matrix"]["max"].tolist()
    assert doc["float64_algorithm_deg"]["pitch"]["max"] == max(short["algorithm"]["pitch"])
    assert doc["family"] == {k: list(v) for k, v in attitude.FIG7_FAMILY.items()}
    assert "median / maximum" in (tmp_path / "mantissa.md").read_text()
    assert (tmp_path / "mantissa.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_study_rejects_bad_parameters(capsys):
    with pytest.raises(ValueError, match="man_bits must be an integer between 2 and 28, not 40"):
        mantissa_study([18, 40], duration=1.0)
    with pytest.raises(ValueError, match="duration must be positive, not 0"):
        mantissa_study([18], duration=0)
    with pytest.raises(ValueError, match="motions must be an integer of at least 2, not 1"):
        mantissa_study([18], duration=1.0, motions=1)
    with pytest.raises(SystemExit) as stop:
        cli.main(["study", "mantissa", "--exp-bits", "1", "--duration", "1"])
    assert stop.value.code == 2 and capsys.readouterr().err == (
        "gyrostab study mantissa: error: argument --exp-bits: must be an integer from 2 to "
        "10, not '1'\n")


def test_study_command_prints_the_figures_and_writes_its_files(tmp_path, capsys):
    assert cli.main(["study", "mantissa", "--bits", "14:18:4", "--duration", "3",
                     "--motions", "2", "--seed", "4", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("2 Fig. 7-like motions (seed 4) of 3 s, 6-bit exponent")
    with open(tmp_path / "mantissa.json") as f:
        doc = json.load(f)
    e = doc["errors_deg"]
    # The 18-bit lines are the table's figures.
    assert out[-3] == (f"6/18 roll: within {e['roll_matrix']['max'][1]:.4f} deg (median "
                       f"{e['roll_matrix']['median'][1]:.4f}) from the matrix and "
                       f"{e['roll_output']['max'][1]:.4f} deg (median "
                       f"{e['roll_output']['median'][1]:.4f}) at the Q2.14 output of float64")
    assert out[-2].startswith("6/18 pitch: within ")
    assert out[-1].startswith("written: ") and str(tmp_path / "mantissa.png") in out[-1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mantissa.csv", "mantissa.json",
                                                         "mantissa.md", "mantissa.png"]


def test_aiding_monte_carlo_bounds_the_drift():
    """Static runs through the core, gyro-only and aided: after two minutes the gyro-only
    one-sigma has grown past a degree (eq. 13 with a 1 s initialisation's bias), the aided
    one stays within the accelerometers' bias of a few mrad."""
    from sim.studies import aiding_montecarlo
    mc = aiding_montecarlo(runs=4, duration=120.0)
    assert mc["gyro"].shape == mc["aided"].shape == (4, 40000, 2)
    assert (mc["sigma_gyro"][-1] > 1.0).all()
    assert (mc["sigma_aided"][-1] < 0.6).all()
    assert (np.abs(mc["aided"][:, -1]) < 1.0).all()


def test_the_aiding_studys_gain_and_gate_sweeps(tmp_path):
    """The design's gains reached from any sweep fly the same flights; another slope flies
    other ones; the tables are written."""
    from sim.studies import aiding_montecarlo, aiding_flights, write_aiding_study
    flights = aiding_flights(names=(), kp_factors=(1.0,), kp_duration=10.0,
                             gate_slopes=(2, 32), innovation_slopes=(64, 0),
                             acceleration_duration=45.0)
    assert flights["rows"] == []
    design, = flights["sweep"]
    same, steep = flights["gate"]
    same_innovation, none = flights["innovation"]
    for entry in (same, same_innovation):
        assert (design["vibration"], design["acceleration"]) == (entry["vibration"],
                                                                 entry["acceleration"])
    assert steep["vibration"] != same["vibration"]
    assert none["acceleration"] != same["acceleration"]
    _, lines = write_aiding_study(aiding_montecarlo(runs=2, duration=2.0), flights,
                                  str(tmp_path), starts=[(10, 83.0, 50.3)])
    assert "| gate slope k | vibration RMS | vibration max | acceleration RMS | " \
           "acceleration max |" in lines
    assert "| innovation slope K | vibration RMS | vibration max | acceleration RMS | " \
           "acceleration max |" in lines
    assert sum(line.startswith("| 32 |") for line in lines) == 1
    assert "| 10 | 83.0 | 50.3 |" in lines


def test_a_start_on_a_slope_converges_slower_through_the_innovation_gate():
    """At rest rolled 10 degrees, the matrix level: within 1 degree in the end either way,
    later with the innovation gate (its floor corrects the start's error at 1/16 of the
    rate until it falls below 7 degrees), and not at once."""
    from sim.studies import aiding_slope_starts
    (tilt, gated, ungated), = aiding_slope_starts(tilts=(10,), duration=150.0)
    assert tilt == 10 and 10.0 < ungated < gated < 150.0
