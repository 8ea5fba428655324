"""Study specs: points, run ids, reproducible random draws, and one-line errors."""

from pathlib import Path

import numpy as np
import pytest

from twin.params import Params
from twin.study.spec import SpecError, load_spec, parse_spec


def spec_of(**tables):
    return parse_spec(tables, source="test.toml")


def test_axes_form_a_cartesian_product_first_axis_slowest():
    spec = spec_of(
        study={"seeds": 2, "seconds": 0.5},
        vary=[{"name": "motor_rw.lpf_cutoff", "values": [10.0, 30.0]},
              {"name": "lqr.max_angle_deg", "grid": {"start": 5, "stop": 15, "num": 3}}],
    )
    assert len(spec.points) == 6
    assert [p.values["motor_rw.lpf_cutoff"] for p in spec.points] == [10.0] * 3 + [30.0] * 3
    # linspace(5, 15, 3) = 5, 10, 15 (closed form)
    assert [p.values["lqr.max_angle_deg"] for p in spec.points[:3]] == [5.0, 10.0, 15.0]
    runs = spec.runs()
    assert [r.run_id for r in runs] == list(range(12))
    assert [(r.point_id, r.seed) for r in runs[:4]] == [(0, 0), (0, 1), (1, 0), (1, 1)]


def test_log_grid_is_geometric():
    spec = spec_of(vary=[{"name": "motor_rw.lpf_cutoff",
                          "grid": {"start": 1, "stop": 100, "num": 3, "log": True}}])
    assert [p.values["motor_rw.lpf_cutoff"] for p in spec.points] == pytest.approx([1, 10, 100])


def test_random_draws_come_from_the_spec_seed():
    tables = dict(study={"seed": 7, "samples": 5},
                  vary=[{"name": "motor_rw.supply_voltage",
                         "random": {"low": 10.0, "high": 12.6}}])
    a, b = spec_of(**tables), spec_of(**tables)
    va = [p.values["motor_rw.supply_voltage"] for p in a.points]
    assert va == [p.values["motor_rw.supply_voltage"] for p in b.points]
    # the same draws as numpy's own generator with that seed
    assert va == np.random.default_rng(7).uniform(10.0, 12.6, 5).tolist()
    c = spec_of(study={"seed": 8, "samples": 5}, vary=tables["vary"])
    assert va != [p.values["motor_rw.supply_voltage"] for p in c.points]


def test_cases_run_settings_and_base():
    spec = spec_of(
        study={"roll0_deg": -2.0},
        base={"robot": {"rim_radius": 0.01}},
        vary=[{"name": "pitch0_deg", "values": [1.0, 3.0]}],
        case=[{"label": "slow", "motor_rw": {"lpf_cutoff": 5.0}},
              {"label": "no-lpf", "motor_rw.lpf_cutoff": 0.0}, {"label": "base"}],
    )
    assert len(spec.points) == 6
    p = spec.points[1]
    assert p.settings["pitch0_deg"] == 1.0 and p.settings["roll0_deg"] == -2.0
    assert p.overrides == {"robot.rim_radius": 0.01, "motor_rw.lpf_cutoff": 0.0}
    assert p.label == "1, no-lpf"
    # a case that leaves a varied name alone reports its base value (Table I / eq. 1: 30)
    assert spec.points[2].values["motor_rw.lpf_cutoff"] == Params().motor_rw.lpf_cutoff


def test_sensors_and_gain_source_can_be_axes():
    from twin.loop import SENSOR_MODES
    from twin.study.spec import SENSORS

    assert SENSORS == SENSOR_MODES
    spec = spec_of(vary=[{"name": "lqr.gain_source", "values": ["derived", "printed"]},
                         {"name": "sensors", "values": list(SENSOR_MODES)}])
    assert len(spec.points) == 6
    p = spec.points[5]
    assert p.settings["sensors"] == "truth" and p.overrides == {"lqr.gain_source": "printed"}
    with pytest.raises(SpecError, match="sensors"):
        spec_of(vary=[{"name": "sensors", "values": ["gy86", "perfect"]}])


def test_integer_parameters_stay_integers():
    spec = spec_of(vary=[{"name": "timing.solver_iterations", "values": [20, 50.0]}])
    assert [type(p.values["timing.solver_iterations"]) for p in spec.points] == [int, int]


def test_run_keys_change_with_what_determines_the_result():
    a = spec_of(vary=[{"name": "motor_rw.lpf_cutoff", "values": [10.0]}]).runs()[0]
    b = spec_of(vary=[{"name": "motor_rw.lpf_cutoff", "values": [11.0]}]).runs()[0]
    c = spec_of(vary=[{"name": "motor_rw.lpf_cutoff", "values": [10.0]}]).runs()[0]
    assert a.key != b.key and a.key == c.key


@pytest.mark.parametrize(("tables", "message"), [
    ({"vary": [{"name": "robot.no_such", "values": [1.0]}]}, "robot.no_such: unknown parameter"),
    ({"vary": [{"name": "nosection.x", "values": [1.0]}]}, "unknown section 'nosection'"),
    ({"vary": [{"name": "robot.rim_radius", "values": [-0.01]}]}, "point 0 (-0.01): robot."),
    ({"vary": [{"name": "robot.rim_radius", "values": [0.1]}]}, "smaller than wheel_radius"),
    ({"vary": [{"name": "robot.rim_radius", "values": [0.01], "grid": {}}]}, "exactly one"),
    ({"vary": [{"name": "robot.rim_radius", "random": {"low": 0, "high": 1}}]},
     "study.samples > 0"),
    ({"vary": [{"name": "robot.rim_radius", "values": ["a"]}]}, "expects a number"),
    ({"vary": [{"name": "timing.solver_iterations", "values": [2.5]}]}, "expects an integer"),
    ({"vary": [{"name": "robot.rim_radius", "values": [0.01]},
               {"name": "robot.rim_radius", "values": [0.02]}]}, "more than one axis"),
    ({"study": {"seeds": 0}}, "study.seeds"),
    ({"study": {"seconds": -1.0}}, "study.seconds: must be > 0"),
    ({"study": {"controller": "magic"}}, "unknown controller 'magic'"),
    ({"study": {"colour": 1}}, "study.colour: unknown key"),
    ({"sweep": {}}, "unknown table(s) sweep"),
    ({"base": {"seconds": 1.0}}, "run settings go in [study]"),
    ({"study": {"plot_metrics": ["nope"]}}, "study.plot_metrics"),
])
def test_bad_specs_fail_with_one_line_naming_the_field(tables, message):
    with pytest.raises(SpecError) as err:
        parse_spec(tables, source="bad.toml")
    text = str(err.value)
    assert text.startswith("bad.toml: ") and message in text and "\n" not in text


@pytest.mark.parametrize("tables", [
    {"study": {"samples": 10**9}, "vary": [{"name": "robot.rim_radius",
                                           "random": {"low": 0.001, "high": 0.01}}]},
    {"vary": [{"name": "robot.rim_radius", "grid": {"start": 0.001, "stop": 0.01,
                                                    "num": 10**8}}]},
])
def test_huge_studies_are_refused_before_anything_is_built(tables):
    # A billion draws or a 1e8-point grid would exhaust memory if built first; the size
    # check must come before the draws (this returns at once, it does not allocate).
    with pytest.raises(SpecError, match="more than 1000000 runs"):
        parse_spec(tables, source="huge.toml")


def test_files_bad_toml_and_params_file(tmp_path: Path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[study\n")
    with pytest.raises(SpecError, match="not valid TOML"):
        load_spec(bad)
    with pytest.raises(SpecError, match="cannot read spec"):
        load_spec(tmp_path / "missing.toml")
    (tmp_path / "base.toml").write_text("[robot]\nrim_radius = 0.008\n")
    ok = tmp_path / "ok.toml"
    ok.write_text('[study]\nparams = "base.toml"\n[[vary]]\nname = "motor_rw.lpf_cutoff"\n'
                  "values = [10.0]\n")
    spec = load_spec(ok)
    assert spec.params_file == str((tmp_path / "base.toml").resolve())
    assert spec.name == "ok"


def test_shipped_specs_validate():
    files = sorted(Path(__file__).parent.parent.joinpath("examples", "studies").glob("*.toml"))
    assert files, "no shipped specs"
    for f in files:
        spec = load_spec(f)
        assert spec.points and len(spec.runs()) <= 400, f.name


def test_gains_are_settings_and_reproduce_the_twin_controllers():
    from twin.controllers import SurveyLqr, SurveyPid, make_controller, survey_lqr_gain
    from twin.model import derived_model
    from twin.study.gains import controller_options

    spec = spec_of(study={"controller": "pid"},
                   vary=[{"name": "pid.roll_kp", "values": [20.0, 2000.0]}])
    p = spec.points[1]
    assert p.settings["pid.roll_kp"] == 2000.0 and "pid.roll_kp" not in p.overrides
    ctrl = make_controller("pid", Params(), **controller_options({"pid.roll_kp": 2000.0}))
    assert isinstance(ctrl, SurveyPid) and ctrl.roll.g.kp == 2000.0 and ctrl.pitch.g.kp == 300.0
    # with the default weights the study's LQR is the survey design of survey_lqr_gain
    # (Q = diag(350, 10, 100, 10), R = 1 on each axis), bit for bit
    lqr = make_controller("survey-lqr", Params(), **controller_options({"survey_lqr.q1": 350.0}))
    assert isinstance(lqr, SurveyLqr)
    # designed on the model lqr.gain_source names: the derived one by default
    m, prm = derived_model(Params()), Params()
    for i, (axis, supply) in enumerate((("roll", prm.motor_rw.supply_voltage),
                                        ("pitch", prm.motor_wheel.supply_voltage))):
        expected = survey_lqr_gain(*m.axis(axis), supply, prm.timing.control_dt)
        assert np.array_equal(lqr.k[i], expected.ravel())
    # the survey's pitch order (q5..q8 = wheel angle, wheel rate, angle, rate) lands in
    # the controller's (angle, rate, wheel angle, wheel rate)
    w = controller_options({"survey_lqr.q5": 1.0, "survey_lqr.q7": 2.0})["weights"]
    assert w.q_pitch == (2.0, 10.0, 1.0, 10.0)
    with pytest.raises(SpecError, match="R positive definite"):
        spec_of(vary=[{"name": "survey_lqr.r1", "values": [0.0]}])
