"""Motors, gears and delays in studies: sweepable by dotted path, checked at load time, new
columns only where a motor is, and nothing changed for studies without these sections."""

from pathlib import Path

import pandas as pd
import pytest

from workbench.cli import main
from workbench.study.build import build_model
from workbench.study.cases import expand
from workbench.study.loader import StudyError, load_study

ROOT = Path(__file__).resolve().parents[2]
MOTOR = ("{torque_constant_Nm_A: 0.1, resistance_ohm: 0.3, current_limit_A: 30, "
         "supply_voltage_V: 24, gear_ratio: 15}")


def _shipped():
    for path in sorted((ROOT / "studies").glob("*.yaml")) + sorted((ROOT / "studies" / "thesis").glob("*.yaml")):
        if path.name == "printed.yaml":
            continue
        config = load_study(path)
        folder = ROOT / "results" / ("thesis" if path.parent.name == "thesis" else "") / config.name
        if (folder / "cases.csv").exists():
            yield path, folder


@pytest.mark.parametrize("path,folder", list(_shipped()), ids=lambda v: getattr(v, "stem", ""))
def test_shipped_studies_keep_their_case_ids(path, folder):
    # The optional sections (model.drive, timing) are left out of the hash while unset, so the
    # committed tables still belong to their studies.
    ids = [c.case_id for c in expand(load_study(path))]
    table = pd.read_csv(folder / "cases.csv", usecols=["case_id"], dtype=str)
    assert ids == table["case_id"].tolist()


def _study(tmp_path, body: str) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(body)
    return path


def test_a_motor_and_a_delay_run_in_a_study_with_new_columns(tmp_path):
    path = _study(tmp_path, f"""
name: motors
model: {{drive: {MOTOR}}}
controllers: {{lqr: {{kind: lqr, integral: true}}}}
scenarios: [{{kind: initial_tilt, pitch_deg: 5, duration_s: 2}}]
timing: {{computation_delay_s: 0.002}}
sweep: {{grid: {{model.drive.gear_ratio: [5, 15], model.drive.supply_voltage_V: [12, 48],
                 timing.transport_delay_s: [0.0, 0.004]}}}}
""")
    config = load_study(path)
    cases = expand(config)
    assert len(cases) == 8 and len({c.case_id for c in cases}) == 8
    model = build_model(cases[0].model)
    assert model.drive.motor.gear_ratio == 5 and model.drive.torque_limit_Nm > 0
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    table = pd.read_csv(tmp_path / "out" / "motors" / "cases.csv")
    for column in ("peak_motor_current_A", "peak_motor_speed_rad_s", "voltage_limited_fraction",
                   "supply_energy_J"):
        assert table[column].notna().all(), column
    assert (table["peak_motor_current_A"] <= 30 + 1e-9).all()
    # More gear: more motor speed for the same recovery.
    by_gear = table.groupby("model.drive.gear_ratio")["peak_motor_speed_rad_s"].max()
    assert by_gear[15] > by_gear[5]


def test_without_a_motor_there_are_no_motor_columns(tmp_path):
    path = _study(tmp_path, """
name: plain
controllers: {lqr: {kind: lqr, integral: true}}
scenarios: [{kind: initial_tilt, pitch_deg: 3, duration_s: 1}]
""")
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    table = pd.read_csv(tmp_path / "out" / "plain" / "cases.csv")
    assert "peak_motor_current_A" not in table.columns


@pytest.mark.parametrize("key,value", [("resistance_ohm", -0.5), ("gear_ratio", 0)])
def test_bad_drive_numbers_name_the_key(tmp_path, key, value):
    numbers = dict(torque_constant_Nm_A=0.1, resistance_ohm=0.3, current_limit_A=30,
                   supply_voltage_V=24, gear_ratio=15)
    numbers[key] = value
    motor = "{" + ", ".join(f"{k}: {v}" for k, v in numbers.items()) + "}"
    path = _study(tmp_path, f"""
name: bad
model: {{drive: {motor}}}
controllers: {{lqr: {{kind: lqr}}}}
""")
    with pytest.raises(StudyError) as err:
        load_study(path)
    assert f"model.drive.{key}: Input should be greater than 0" in str(err.value)


def test_a_swept_rate_or_delay_is_checked_at_load_time(tmp_path):
    path = _study(tmp_path, """
name: bad_sweep
controllers: {lqr: {kind: lqr}}
scenarios: [{kind: initial_tilt}]
sweep: {grid: {timing.computation_delay_s: [0.0, -0.01]}}
""")
    with pytest.raises(StudyError, match="timing.computation_delay_s"):
        load_study(path)
    path = _study(tmp_path, """
name: bad_rate
controllers: {lqr: {kind: lqr}}
scenarios: [{kind: initial_tilt}]
sweep: {grid: {controllers.lqr.sample_hz: [100, 0]}}
""")
    with pytest.raises(StudyError, match="sample_hz"):
        load_study(path)


def test_a_drive_too_weak_for_the_push_is_a_fall_in_the_table_not_a_crash(tmp_path):
    path = _study(tmp_path, """
name: weak
model: {drive: {torque_constant_Nm_A: 0.02, resistance_ohm: 1.0, current_limit_A: 5,
                supply_voltage_V: 12, gear_ratio: 5}}
controllers: {lqr: {kind: lqr, integral: true}}
scenarios: [{kind: initial_tilt, pitch_deg: 10, duration_s: 2}]
""")
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    table = pd.read_csv(tmp_path / "out" / "weak" / "cases.csv")
    assert bool(table["fell"].iloc[0]) and table["error"].isna().all()


def test_a_delay_limit_over_the_loop_rate(tmp_path):
    # The lowest loop rate for a 15 ms computation delay: the sampled-data criterion.
    path = _study(tmp_path, """
name: rate_limit
controllers: {lqr: {kind: lqr, integral: true}}
timing: {computation_delay_s: 0.015}
limits:
  - {parameter: controllers.lqr.sample_hz, range: [20, 1000], criterion: linear_stable,
     scan_points: 9, tolerance: 0.5}
""")
    config = load_study(path)
    from workbench.study.limits import find_limits

    (record,) = find_limits(config)
    assert record["status"] == "found"
    assert record["crossings"][0]["direction"] == "holds_above"
    assert 20 < record["value"] < 1000


SENSED = """
name: sensed
controllers:
  a: {kind: lqr, integral: true}
  b: {kind: lqr, integral: true, bryson: {pitch_deg: 8}}
scenarios: [{kind: initial_tilt, pitch_deg: 3, duration_s: 1.5}]
sensors: {imu: {rate_hz: 500, gyro_bias_rad_s: 0.01}, seed: 4}
estimator: {kind: complementary, crossover_hz: 0.3}
sweep: {grid: {estimator.crossover_hz: [0.3, 60.0]}}
"""


def test_an_estimator_study_is_reproducible_and_records_a_diverging_filter(tmp_path):
    path = _study(tmp_path, SENSED)
    tables = []
    for run in ("one", "two"):
        assert main(["run", str(path), "--out", str(tmp_path / run), "--quiet"]) == 0
        tables.append(pd.read_csv(tmp_path / run / "sensed" / "cases.csv"))
    columns = ["estimation_rms_pitch_deg", "max_pitch_deg", "fell", "estimator_diverged"]
    pd.testing.assert_frame_equal(tables[0][columns], tables[1][columns])
    table = tables[0]
    assert table["error"].isna().all()
    slow = table[table["estimator.crossover_hz"] == 0.3]
    fast = table[table["estimator.crossover_hz"] == 60.0]
    assert not slow["fell"].any() and (slow["estimation_rms_pitch_deg"] < 2.0).all()
    # A 60 Hz crossover trusts the accelerometer, which the recovery's own accelerations
    # corrupt: the loop through it goes unstable. The rows say so; the sweep went on.
    assert (fast["fell"] | fast["estimator_diverged"]).all()
    # Both controllers saw the same noise at a point (paired comparison): same seed per point.
    cases = expand(load_study(path))
    seeds = {(c.point["estimator.crossover_hz"], c.controller_name): c.noise_seed for c in cases}
    assert seeds[(0.3, "a")] == seeds[(0.3, "b")] != seeds[(60.0, "a")]


@pytest.mark.parametrize("body,message", [
    ("sensors: {imu: {rate_hz: 500}}\n", "sensors: need an estimator"),
    ("model: {kind: spatial}\nsensors: {imu: {rate_hz: 0}}\nestimator: {kind: kalman}\n",
     "sensors.imu.rate_hz"),
    ("sensors: {imu: {rate_hz: -5}}\nestimator: {kind: kalman}\n", "sensors.imu.rate_hz"),
    ("estimator: {kind: magic}\n", "estimator.kind"),
])
def test_bad_sensing_is_refused_naming_the_key(tmp_path, body, message):
    path = _study(tmp_path, "name: s\ncontrollers: {lqr: {kind: lqr}}\n" + body)
    with pytest.raises(StudyError, match=message):
        load_study(path)


def test_a_3d_study_runs_through_its_sensors_and_kalman_filter(tmp_path):
    path = _study(tmp_path, """
name: sensed3d
model: {kind: spatial}
controllers: {lqr: {kind: lqr}}
scenarios: [{kind: push, direction_deg: 45, start_s: 0.2, duration_s: 2}]
sensors: {imu: {rate_hz: 500, gyro_bias_rad_s: 0.002}}
estimator: {kind: kalman}
sweep: {grid: {sensors.encoder.counts_per_rev: [64, 4096]}}
""")
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    folder = tmp_path / "out" / "sensed3d"
    table = pd.read_csv(folder / "cases.csv")
    assert table["error"].isna().all() and not table["fell"].any()
    assert (table["estimation_rms_pitch_deg"] < 1.0).all()
    assert len(set(table["estimation_rms_pitch_deg"])) == 2  # the encoders do enter
    # The report draws roll and pitch against their estimates.
    assert (folder / "figures" / "estimate_push_0_05w_roll.png").exists()


def test_an_imu_rate_the_loop_cannot_run_is_the_cases_error(tmp_path):
    path = _study(tmp_path, """
name: rates
controllers: {lqr: {kind: lqr, integral: true, sample_hz: 100}}
scenarios: [{kind: initial_tilt, pitch_deg: 2, duration_s: 1}]
estimator: {kind: kalman}
sweep: {grid: {sensors.imu.rate_hz: [250, 500]}}
""")
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    table = pd.read_csv(tmp_path / "out" / "rates" / "cases.csv")
    bad = table[table["sensors.imu.rate_hz"] == 250]
    assert bad["error"].str.contains("whole multiple").all()
    assert table[table["sensors.imu.rate_hz"] == 500]["error"].isna().all()
