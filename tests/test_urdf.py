"""URDF generation and the per-link inertia derivation, checked against PyBullet."""

import numpy as np
import pytest

from twin.params import Params
from twin.simulation import Simulation
from twin.urdf import (
    BODY_LINK,
    DEFAULT_URDF_PATH,
    REACTION_WHEEL_JOINT,
    REACTION_WHEEL_LINK,
    WHEEL_JOINT,
    WHEEL_LINK,
    render_urdf,
)


def test_committed_urdf_equals_regenerated():
    # `twin urdf` must have been run after any parameter default changed.
    assert DEFAULT_URDF_PATH.read_text(encoding="utf-8") == render_urdf(Params())


def test_rendered_link_tensors_add_up_to_table_one():
    # Expected values: Table I of Neves & Angélico, copied by hand (kg m²): J_bw = 0.03458
    # (body + travel wheel about roll), J_br = 0.03937 (body + reaction wheel about pitch),
    # J_r = 0.013472, J_w = 0.00077. The URDF holds per-link tensors (docs/model.md); read
    # back from its text they must add up to the printed combinations. The tolerance is
    # the relative rounding of repr(float) (exact up to one ulp per addend).
    import xml.etree.ElementTree as ET

    robot = ET.fromstring(render_urdf(Params()))
    inertia = {
        link.get("name"): {k: float(v) for k, v in link.find("inertial/inertia").attrib.items()
                           if k in ("ixx", "iyy", "izz")}
        for link in robot.iter("link")
    }
    body, wheel, rw = inertia[BODY_LINK], inertia[WHEEL_LINK], inertia[REACTION_WHEEL_LINK]
    assert body["ixx"] + wheel["ixx"] == pytest.approx(0.03458, rel=1e-12)
    assert body["iyy"] + rw["iyy"] == pytest.approx(0.03937, rel=1e-12)
    assert rw["ixx"] == pytest.approx(0.013472, rel=1e-12)
    assert wheel["iyy"] == pytest.approx(0.00077, rel=1e-12)
    # The diametral moments are half the spin moments (thin disk / plate).
    assert wheel["ixx"] == pytest.approx(0.00077 / 2, rel=1e-12)
    assert rw["iyy"] == pytest.approx(0.013472 / 2, rel=1e-12)


@pytest.fixture(scope="module")
def sim():
    s = Simulation(Params())
    yield s
    s.close()


def test_pybullet_reports_the_derived_masses_inertias_and_coms(sim):
    rb = sim.params.robot
    c = sim.client
    expected = {
        WHEEL_LINK: (rb.wheel_mass, (rb.wheel_diametral_inertia, rb.wheel_inertia,
                                     rb.wheel_diametral_inertia), (0, 0, 0)),
        BODY_LINK: (rb.body_mass, (rb.body_roll_inertia, rb.body_pitch_inertia,
                                   rb.body_yaw_inertia), (0, 0, rb.body_com_height)),
        REACTION_WHEEL_LINK: (rb.rw_mass, (rb.rw_inertia, rb.rw_diametral_inertia,
                                           rb.rw_diametral_inertia), (0, 0, 0)),
    }
    for link, (mass, inertia, com) in expected.items():
        info = c.getDynamicsInfo(sim.robot, sim.links[link])
        assert info[0] == pytest.approx(mass, rel=1e-12)
        np.testing.assert_allclose(info[2], inertia, rtol=1e-12)
        # The base's inertial frame is its origin; links report it relative to the link.
        if link != WHEEL_LINK:
            np.testing.assert_allclose(info[3], com, atol=1e-12)
    # Combined moments as PyBullet holds them equal Table I.
    inertia = {name: c.getDynamicsInfo(sim.robot, sim.links[name])[2] for name in expected}
    assert inertia[BODY_LINK][0] + inertia[WHEEL_LINK][0] == pytest.approx(
        rb.body_wheel_roll_inertia)
    assert inertia[BODY_LINK][1] + inertia[REACTION_WHEEL_LINK][1] == pytest.approx(
        rb.body_rw_pitch_inertia)
    assert inertia[REACTION_WHEEL_LINK][0] == pytest.approx(rb.rw_inertia)
    assert inertia[WHEEL_LINK][1] == pytest.approx(rb.wheel_inertia)


def test_com_positions_in_the_world_match_the_geometry(sim):
    # Upright, resting: body CM at L above the axle, RW centre at L + d (Table I).
    sim.reset()
    rb = sim.params.robot
    c = sim.client
    axle = np.asarray(c.getBasePositionAndOrientation(sim.robot)[0])
    body = np.asarray(c.getLinkState(sim.robot, sim.links[BODY_LINK])[0])
    rw = np.asarray(c.getLinkState(sim.robot, sim.links[REACTION_WHEEL_LINK])[0])
    assert axle[2] == pytest.approx(rb.wheel_radius - sim.contact_depth, abs=1e-9)
    np.testing.assert_allclose(body - axle, [0, 0, rb.body_com_height], atol=1e-9)
    np.testing.assert_allclose(rw - axle, [0, 0, rb.rw_height], atol=1e-9)


def test_joints_are_found_by_name(sim):
    assert set(sim.joints) == {WHEEL_JOINT, REACTION_WHEEL_JOINT}
