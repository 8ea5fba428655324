"""Sensor, estimator and actuation parameter sections."""

import dataclasses
import math
import tomllib

import pytest

from twin.params import ParameterError, Params, load_params
from twin.sensor_params import Actuation, Encoders, Estimator, Imu


@pytest.mark.parametrize("section", [Imu, Encoders, Estimator, Actuation])
def test_every_field_has_unit_doc_and_source(section):
    for f in dataclasses.fields(section):
        assert f.metadata["unit"] and f.metadata["doc"] and f.metadata["source"], f.name


def test_noise_per_sample_from_datasheet_density():
    # PS-MPU-6000A 6.1/6.2 densities times sqrt(DLPF_CFG=0 bandwidth: 256 Hz gyro,
    # 260 Hz accel, register map reg. 26), closed form.
    imu = Imu()
    assert imu.gyro_noise_sigma == pytest.approx(math.radians(0.005 * 16.0))
    assert imu.accel_noise_sigma(9.8) == pytest.approx(400e-6 * 9.8 * math.sqrt(260.0))
    assert imu.gyro_lsb_per_rad_s == pytest.approx(131.0 * 180.0 / math.pi)


def test_non_idealities_off_by_default():
    a = Actuation()
    assert (a.backlash_rw_deg, a.backlash_wheel_deg, a.deadzone_duty) == (0.0, 0.0, 0.0)
    assert (a.delay_samples, a.pwm_bits, a.battery_model) == (0, 0, "constant")


def test_params_carry_sections_and_overrides():
    p = Params().replace({"imu.gyro_range_dps": 500, "actuation.backlash_rw_deg": 1.5})
    assert p.imu.gyro_range_dps == 500 and p.actuation.backlash_rw_deg == 1.5
    assert tomllib.loads(p.to_toml())["actuation"]["backlash_rw_deg"] == 1.5


@pytest.mark.parametrize(
    "key,value",
    [("imu.gyro_range_dps", 300), ("imu.accel_range_g", 3), ("imu.dlpf_cfg", 7),
     ("actuation.battery_model", "nimh"), ("actuation.deadzone_duty", -0.1),
     ("encoders.rw_counts_per_rev", 0)],
)
def test_bad_values_name_the_field(key, value):
    with pytest.raises(ParameterError, match=key.split(".")[1]):
        Params().replace({key: value})


def test_toml_round_trip(tmp_path):
    p = Params().replace({"estimator.float32": True, "encoders.speed_lpf_cutoff_hz": 5.0})
    path = tmp_path / "p.toml"
    path.write_text(p.to_toml())
    assert load_params(path) == p


def test_ideal_copies_remove_errors():
    imu = Imu().ideal()
    assert imu.gyro_noise_sigma == 0.0 and not imu.quantize and imu.gyro_bias_sigma == 0.0
    assert Encoders().ideal().rw_counts_per_rev == 1 << 20
