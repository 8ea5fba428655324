"""Parameters: Table I defaults, derived values, TOML overrides and clear errors."""

import pytest

from twin.params import ParameterError, Params, load_params


def test_defaults_are_table_one():
    # Expected values: Table I of Neves & Angélico, copied by hand.
    rb = Params().robot
    assert (rb.reaction_wheel_radius, rb.wheel_radius) == (0.2, 0.071)
    assert (rb.body_com_height, rb.rw_offset) == (0.18632, 0.1503)
    assert (rb.rw_mass, rb.body_mass, rb.wheel_mass) == (0.47568, 1.23913, 0.30220)
    assert (rb.rw_inertia, rb.wheel_inertia) == (0.013472, 0.00077)
    assert (rb.body_rw_pitch_inertia, rb.body_wheel_roll_inertia) == (0.03937, 0.03458)
    m = Params().motor_rw
    assert (m.torque_constant, m.emf_constant, m.resistance, m.viscous_friction) == (
        0.3383, 0.9454, 0.6, 0.1)
    w = Params().motor_wheel
    assert (w.torque_constant, w.emf_constant, w.resistance, w.viscous_friction) == (
        0.3531, 1.3465, 2.4, 0.1)


def test_derived_values_are_properties():
    p = Params().replace({"robot.rw_inertia": 0.0136, "robot.body_rw_pitch_inertia": 0.03937})
    # J_br - J_r/2 with the overridden J_r: derived, never a stale copy.
    assert p.robot.body_pitch_inertia == pytest.approx(0.03937 - 0.0068)
    assert p.motor_rw.stall_torque == pytest.approx(0.3383 * 12 / 0.6)


def test_toml_override_any_subset(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[robot]\nrim_radius = 0.01\n[motor_rw]\nresistance = 0.7\n")
    p = load_params(f)
    assert p.robot.rim_radius == 0.01
    assert p.motor_rw.resistance == 0.7
    assert p.robot.wheel_radius == 0.071  # untouched


def test_toml_round_trip(tmp_path):
    p = Params().replace({"robot.rim_radius": 0.008, "lqr.gain_source": "derived"})
    f = tmp_path / "all.toml"
    f.write_text(p.to_toml())
    assert load_params(f) == p


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[robot]\nwheel_mass = -1.0\n",
         "robot.wheel_mass: must be >= 0.001 kg (valid range [0.001, 100] kg), got -1.0"),
        ("[robot]\nwheel_radius = 0\n",
         "robot.wheel_radius: must be >= 0.005 m (valid range [0.005, 1] m), got 0"),
        ("[robot]\nmass = 1.0\n", "robot.mass: unknown parameter"),
        ("[robt]\nmass = 1.0\n", "robt: unknown parameter section"),
        ('[motor_rw]\nresistance = "low"\n', "motor_rw.resistance: expected a number"),
        ("[timing]\ncontrol_dt_us = 1500\n", "timing.control_dt_us: 1500 us is not a whole"),
        ("[timing]\nphysics_dt_us = 0.5\n", "timing.physics_dt_us: expected an integer"),
        ("[lqr]\ngain_source = 'magic'\n", "lqr.gain_source: expected one of"),
        ("robot = 3\n", "robot: expected a table"),
        ("[robot\n", "not valid TOML"),
    ],
)
def test_bad_files_name_the_field(tmp_path, text, message):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ParameterError) as info:
        load_params(f)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_file_is_a_parameter_error(tmp_path):
    with pytest.raises(ParameterError, match="cannot read parameter file"):
        load_params(tmp_path / "nope.toml")


def test_rim_must_be_smaller_than_wheel():
    with pytest.raises(ParameterError, match="rim_radius: must be smaller"):
        Params().replace({"robot.rim_radius": 0.08})


def test_body_inertia_must_obey_the_triangle_inequality():
    # +15 % J_r with J_br set independently to Table I's value takes J_r/2 more from the
    # body's pitch moment (J_br - J_r/2): 0.03186 + 0.00207 < 0.03420 (roll), not a rigid
    # body; PyBullet would zero it.
    with pytest.raises(ParameterError, match="triangle inequality"):
        Params().replace({"robot.rw_inertia": 0.013472 * 1.15,
                          "robot.body_rw_pitch_inertia": 0.03937})


def test_rw_inertia_moves_j_br_by_half_its_change():
    # Table I's J_br holds J_r/2 (twin.params.COUPLINGS): an override of J_r alone keeps
    # the body's own pitch moment J_br - J_r/2 = 0.03937 - 0.013472/2 fixed.
    own = 0.03937 - 0.013472 / 2
    for factor in (0.85, 1.15):
        p = Params().replace({"robot.rw_inertia": 0.013472 * factor})
        assert p.robot.body_pitch_inertia == pytest.approx(own, rel=1e-12)
        assert p.robot.body_rw_pitch_inertia == pytest.approx(own + 0.013472 * factor / 2)
    # J_w and J_bw alike (J_bw holds J_w/2)
    p = Params().replace({"robot.wheel_inertia": 0.001})
    assert p.robot.body_roll_inertia == pytest.approx(0.03458 - 0.00077 / 2, rel=1e-12)
    # J_br given too: taken as it is (set independently)
    p = Params().replace({"robot.rw_inertia": 0.0155, "robot.body_rw_pitch_inertia": 0.041})
    assert p.robot.body_rw_pitch_inertia == 0.041


def test_parameter_file_couples_like_replace(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[robot]\nrw_inertia = 0.0155\n")
    assert load_params(f) == Params().replace({"robot.rw_inertia": 0.0155})
    # a full parameter file (what `telemetry fit` writes) reads back unchanged
    p = Params().replace({"robot.rw_inertia": 0.0155})
    f.write_text(p.to_toml())
    assert load_params(f) == p


def test_describe_lists_every_parameter_with_unit_and_meaning():
    rows = {i.name: i for i in Params().describe()}
    assert set(rows) == set(Params().flat())
    assert rows["robot.rw_inertia"].unit == "kg m^2"
    assert rows["robot.rw_inertia"].doc.startswith("J_r")
