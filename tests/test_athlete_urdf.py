"""The committed ATHLETE URDF is the generator's output, and it says what the table says."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from robot_models import athlete_urdf, load
from robot_models.athlete import joint_names
from robot_models.athlete_params import JOINT_KINDS, PARAMS
from robot_models.athlete_urdf import (
    URDF_PATH,
    box_inertia,
    chassis_inertia,
    cylinder_inertia,
    generate_urdf,
)


def test_committed_urdf_is_the_generator_output():
    committed = URDF_PATH.read_text(encoding="utf-8")
    assert committed == generate_urdf(), "run: python -m robot_models.athlete_urdf"


def test_generator_is_deterministic_and_check_mode(tmp_path, capsys):
    out = tmp_path / "athlete.urdf"
    assert athlete_urdf.main(["-o", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == generate_urdf()
    assert athlete_urdf.main(["--check", "-o", str(out)]) == 0
    out.write_text(out.read_text(encoding="utf-8").replace("1.375", "1.4", 1), encoding="utf-8")
    assert athlete_urdf.main(["--check", "-o", str(out)]) == 1
    assert "stale" in capsys.readouterr().out


@pytest.fixture(scope="module")
def tree():
    return ET.parse(URDF_PATH).getroot()


def test_joints_names_order_and_limits(tree):
    revolute = [j for j in tree.iter("joint") if j.get("type") == "revolute"]
    fixed = [j for j in tree.iter("joint") if j.get("type") == "fixed"]
    assert len(revolute) == 36
    assert [j.get("name") for j in fixed] == [f"limb{i}_tool_joint" for i in range(1, 7)]
    assert tuple(j.get("name") for j in revolute) == joint_names()
    assert [j.get("name") for j in revolute[:6]] == [f"limb1_{k}" for k in JOINT_KINDS]
    for j in revolute:
        kind = PARAMS.joint(j.get("name").split("_")[1])
        lim = j.find("limit")
        assert float(lim.get("lower")) == kind.lower
        assert float(lim.get("upper")) == kind.upper
        assert float(lim.get("effort")) == kind.effort
        assert float(lim.get("velocity")) == kind.velocity
        axis = [float(a) for a in j.find("axis").get("xyz").split()]
        assert axis == [1.0 if a == kind.axis else 0.0 for a in "xyz"]


def test_link_masses_and_total(tree):
    masses = {
        link.get("name"): float(link.find("inertial/mass").get("value"))
        for link in tree.iter("link")
    }
    assert masses["chassis"] == 300.0
    for i in range(1, 7):
        assert masses[f"limb{i}_hip"] == 10.0
        assert masses[f"limb{i}_thigh"] == 14.0
        assert masses[f"limb{i}_knee"] == 6.0
        assert masses[f"limb{i}_shin"] == 10.0
        assert masses[f"limb{i}_ankle"] == 5.0
        assert masses[f"limb{i}_foot"] == 27.0
        assert masses[f"limb{i}_tool"] == 14.0
    assert sum(masses.values()) == pytest.approx(816.0)  # 300 + 6 x 86, near S4's 850 kg
    assert PARAMS.total_mass == pytest.approx(816.0)


def test_every_link_has_box_or_cylinder_geometry(tree):
    for link in tree.iter("link"):
        for tag in ("visual", "collision"):
            shapes = [g.tag for el in link.findall(tag) for g in el.find("geometry")]
            assert shapes, f"{link.get('name')} has no {tag}"
            assert set(shapes) <= {"box", "cylinder"}


def test_pinocchio_reads_back_the_table():
    robot = load("athlete")
    model = robot.model
    assert (model.nq, model.nv) == (43, 42)
    assert pin.computeTotalMass(model) == pytest.approx(816.0)
    assert robot.limits.names == joint_names()
    for i in range(1, 7):
        thigh = model.inertias[model.getJointId(f"limb{i}_hp")]
        assert thigh.mass == pytest.approx(14.0)
        assert thigh.lever == pytest.approx([0.295, 0.0, 0.0])  # middle of the 0.59 m thigh
        # the wheel (14 kg) is merged into the foot body by Pinocchio: 27 + 14 kg
        foot = model.inertias[model.getJointId(f"limb{i}_ar")]
        assert foot.mass == pytest.approx(41.0)
        assert foot.lever[0] == pytest.approx((27 * 0.25 + 14 * 0.50) / 41)


def test_primitive_inertias_by_hand():
    # solid cylinder m = 12 kg, r = 0.1 m, L = 0.6 m along x:
    # about x: m r^2 / 2 = 0.06; across: m (3 r^2 + L^2) / 12 = (0.03 + 0.36) = 0.39
    assert cylinder_inertia(12.0, 0.1, 0.6, "x") == pytest.approx([0.06, 0.39, 0.39])
    assert cylinder_inertia(12.0, 0.1, 0.6, "y") == pytest.approx([0.39, 0.06, 0.39])
    # box 12 kg, 1 x 2 x 3 m: m/12 (b^2 + c^2, a^2 + c^2, a^2 + b^2) = (13, 10, 5)
    assert box_inertia(12.0, (1.0, 2.0, 3.0)) == pytest.approx([13.0, 10.0, 5.0])


def test_chassis_ring_inertia_by_hand():
    # six beams of 50 kg, length s = 1.375 m (the hexagon's side = its circumradius), width
    # w = 0.2 m, height h = 0.3 m, centres at the apothem a = 1.375 cos 30 deg from the centre.
    s, w, h, m = 1.375, 0.2, 0.3, 50.0
    a = 1.375 * math.cos(math.radians(30.0))
    izz = 6 * (m * (s**2 + w**2) / 12 + m * a**2)
    # about a horizontal axis: each beam's own inertia averages to (I_long + I_across) / 2
    # over the six orientations, plus m a^2 / 2 on average from the parallel-axis term
    i_long, i_across = m * (w**2 + h**2) / 12, m * (s**2 + h**2) / 12
    ixx = 6 * (0.5 * (i_long + i_across) + 0.5 * m * a**2)
    inertia = chassis_inertia()
    assert inertia == pytest.approx(np.diag([ixx, ixx, izz]), abs=1e-9)
