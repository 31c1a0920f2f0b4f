"""The robot MJCF models against their data sheets (robots/go1.md, robots/anymal_c.md).

Everything here runs on CPU with C MuJoCo, plus `mjx.put_model` and one compiled MJX forward
kinematics of the Go1 checked against C MuJoCo.
"""

from __future__ import annotations

import os
import re

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from egait.robots import ANYMAL_C, ASSETS_DIR, GO1, ROBOTS

ROBOT_LIST = [GO1, ANYMAL_C]

# ---------------------------------------------------------------------------------------------
# Data-sheet values, copied from the tables (mass, CoM pos, inertial quat w x y z, diaginertia).

GO1_INERTIALS = {
    "trunk": (5.204, (0.0223, 0.002, -0.0005), (-0.00342088, 0.705204, 0.000106698, 0.708996),
              (0.0716565, 0.0630105, 0.0168101)),
    "FR_hip": (0.68, (-0.0049166, 0.00762615, -8.865e-05), (0.507341, 0.514169, 0.495027, 0.482891),
               (0.000734064, 0.000468438, 0.000398719)),
    "FL_hip": (0.68, (-0.0049166, -0.00762615, -8.865e-05), (0.482891, 0.495027, 0.514169, 0.507341),
               (0.000734064, 0.000468438, 0.000398719)),
    "RR_hip": (0.68, (0.0049166, 0.00762615, -8.865e-05), (0.495027, 0.482891, 0.507341, 0.514169),
               (0.000734064, 0.000468438, 0.000398719)),
    "RL_hip": (0.68, (0.0049166, -0.00762615, -8.865e-05), (0.514169, 0.507341, 0.482891, 0.495027),
               (0.000734064, 0.000468438, 0.000398719)),
}
for _leg in ("FR", "RR"):
    GO1_INERTIALS[f"{_leg}_thigh"] = (1.009, (-0.00304722, 0.019315, -0.0305004),
                                      (0.65243, -0.0272313, 0.0775126, 0.753383),
                                      (0.00478717, 0.00460903, 0.000709268))
for _leg in ("FL", "RL"):
    GO1_INERTIALS[f"{_leg}_thigh"] = (1.009, (-0.00304722, -0.019315, -0.0305004),
                                      (0.753383, 0.0775126, -0.0272313, 0.65243),
                                      (0.00478717, 0.00460903, 0.000709268))
for _leg in ("FR", "FL", "RR", "RL"):  # the four calves are identical (not mirrored)
    GO1_INERTIALS[f"{_leg}_calf"] = (0.195862, (0.00429862, 0.000976676, -0.146197),
                                     (0.691246, 0.00357467, 0.00511118, 0.722592),
                                     (0.00149767, 0.00148468, 3.58427e-05))

# body: (parent, pos); every Go1 body frame has identity orientation
GO1_TREE = {
    "FR_hip": ("trunk", (0.1881, -0.04675, 0)), "FR_thigh": ("FR_hip", (0, -0.08, 0)),
    "FR_calf": ("FR_thigh", (0, 0, -0.213)),
    "FL_hip": ("trunk", (0.1881, 0.04675, 0)), "FL_thigh": ("FL_hip", (0, 0.08, 0)),
    "FL_calf": ("FL_thigh", (0, 0, -0.213)),
    "RR_hip": ("trunk", (-0.1881, -0.04675, 0)), "RR_thigh": ("RR_hip", (0, -0.08, 0)),
    "RR_calf": ("RR_thigh", (0, 0, -0.213)),
    "RL_hip": ("trunk", (-0.1881, 0.04675, 0)), "RL_thigh": ("RL_hip", (0, 0.08, 0)),
    "RL_calf": ("RL_thigh", (0, 0, -0.213)),
}

# joint: (axis, range)
GO1_JOINTS = {}
for _leg in ("FR", "FL", "RR", "RL"):
    GO1_JOINTS[f"{_leg}_hip_joint"] = ((1, 0, 0), (-0.863, 0.863))
    GO1_JOINTS[f"{_leg}_thigh_joint"] = ((0, 1, 0), (-0.686, 4.501))
    GO1_JOINTS[f"{_leg}_calf_joint"] = ((0, 1, 0), (-2.818, -0.888))

_A_HIP_L = (2.781, (0.0566606, -0.015294, -0.00829784), (-0.127978, 0.709783, -0.135278, 0.679359),
            (0.00585729, 0.00491868, 0.00329081))
_A_HIP_R = (2.781, (0.0567633, 0.015294, -0.00829784), (0.13524, 0.679072, 0.127985, 0.710065),
            (0.00585928, 0.0049205, 0.00329064))
_A_THIGH_L = (3.071, (0.0308147, 4.64995e-05, -0.245696), (0.993166, -0.00515309, -0.0806592, 0.0841972),
              (0.03025, 0.0298943, 0.00418465))
_A_THIGH_R = (3.071, (0.0308147, 4.64995e-05, -0.245696), (0.992775, -0.00512735, -0.0806685, 0.0886811),
              (0.0302511, 0.0298933, 0.0041845))
_A_SHANK_L = (0.58842, (0.005462, -0.0612528, -0.0806598), (0.992934, -0.115904, -0.00105487, -0.0254421),
              (0.0101637, 0.00923838, 0.00111927))
_A_SHANK_R = (0.58842, (0.005462, 0.0612528, -0.0806598), (0.992934, 0.115904, -0.00105487, 0.0254421),
              (0.0101637, 0.00923838, 0.00111927))
ANYMAL_INERTIALS = {
    "base": (19.2035, (0.0025, 0, 0.0502071), (0.5, 0.5, 0.5, 0.5), (0.639559, 0.624031, 0.217374)),
    # the data sheet's rows: LF and RH share one set of values, RF and LH the other
    "LF_HIP": _A_HIP_L, "RH_HIP": _A_HIP_L, "RF_HIP": _A_HIP_R, "LH_HIP": _A_HIP_R,
    "LF_THIGH": _A_THIGH_L, "RH_THIGH": _A_THIGH_L, "RF_THIGH": _A_THIGH_R, "LH_THIGH": _A_THIGH_R,
    "LF_SHANK": _A_SHANK_L, "RH_SHANK": _A_SHANK_L, "RF_SHANK": _A_SHANK_R, "LH_SHANK": _A_SHANK_R,
}

# body: (parent, pos, quat)
ANYMAL_TREE = {
    "LF_HIP": ("base", (0.2999, 0.104, 0), (0.258819, 0.965926, 0, 0)),
    "LF_THIGH": ("LF_HIP", (0.0599, -0.0725816, -0.041905), (0.183013, -0.683013, 0.683013, 0.183013)),
    "LF_SHANK": ("LF_THIGH", (0.1003, 0, -0.285), (1, 0, 0, 0)),
    "RF_HIP": ("base", (0.2999, -0.104, 0), (0.258819, -0.965926, 0, 0)),
    "RF_THIGH": ("RF_HIP", (0.0599, 0.0725816, -0.041905), (0.183013, 0.683013, 0.683013, -0.183013)),
    "RF_SHANK": ("RF_THIGH", (0.1003, 0, -0.285), (1, 0, 0, 0)),
    "LH_HIP": ("base", (-0.2999, 0.104, 0), (0, 0, 0.965926, -0.258819)),
    "LH_THIGH": ("LH_HIP", (0.0599, 0.0725816, -0.041905), (0.183013, 0.683013, 0.683013, -0.183013)),
    "LH_SHANK": ("LH_THIGH", (0.1003, 0, -0.285), (1, 0, 0, 0)),
    "RH_HIP": ("base", (-0.2999, -0.104, 0), (0, 0, -0.965926, -0.258819)),
    "RH_THIGH": ("RH_HIP", (0.0599, -0.0725816, -0.041905), (-0.183013, 0.683013, -0.683013, -0.183013)),
    "RH_SHANK": ("RH_THIGH", (0.1003, 0, -0.285), (1, 0, 0, 0)),
}

# joint: (local axis, range)
ANYMAL_JOINTS = {
    "LF_HAA": ((1, 0, 0), (-0.72, 0.49)), "LF_HFE": ((1, 0, 0), (-9.42478, 9.42478)),
    "LF_KFE": ((1, 0, 0), (-9.42478, 9.42478)),
    "RF_HAA": ((1, 0, 0), (-0.49, 0.72)), "RF_HFE": ((-1, 0, 0), (-9.42478, 9.42478)),
    "RF_KFE": ((-1, 0, 0), (-9.42478, 9.42478)),
    "LH_HAA": ((-1, 0, 0), (-0.72, 0.49)), "LH_HFE": ((1, 0, 0), (-9.42478, 9.42478)),
    "LH_KFE": ((1, 0, 0), (-9.42478, 9.42478)),
    "RH_HAA": ((-1, 0, 0), (-0.49, 0.72)), "RH_HFE": ((-1, 0, 0), (-9.42478, 9.42478)),
    "RH_KFE": ((-1, 0, 0), (-9.42478, 9.42478)),
}

# foot geom: (body, pos, radius)
GO1_FEET = {leg: (f"{leg}_calf", (0, 0, -0.213), 0.023) for leg in ("FR", "FL", "RR", "RL")}
ANYMAL_FEET = {
    "LF_FOOT": ("LF_SHANK", (0.01305, -0.08795, -0.31547), 0.03),
    "RF_FOOT": ("RF_SHANK", (0.01305, 0.08795, -0.31547), 0.03),
    "LH_FOOT": ("LH_SHANK", (0.01305, 0.08795, -0.31547), 0.03),
    "RH_FOOT": ("RH_SHANK", (0.01305, -0.08795, -0.31547), 0.03),
}
FOOT_SOLIMP = {"go1": (0.015, 1, 0.031), "anymal_c": (0.015, 1, 0.03)}

SHEET = {
    "go1": dict(inertials=GO1_INERTIALS, joints=GO1_JOINTS, feet=GO1_FEET, armature=0.01),
    "anymal_c": dict(inertials=ANYMAL_INERTIALS, joints=ANYMAL_JOINTS, feet=ANYMAL_FEET, armature=0.0),
}

# trunk-height band (m) after 2 s of PD-held default pose, and what was measured when written
SETTLE_BAND = {"go1": (0.25, 0.36), "anymal_c": (0.44, 0.53)}  # measured: 0.2642, 0.4763


@pytest.fixture(scope="module", params=ROBOT_LIST, ids=lambda r: r.name)
def robot_model(request):
    robot = request.param
    return robot, mujoco.MjModel.from_xml_path(robot.mjcf_path)


def _quat_close(a, b, atol=1e-6):
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    return np.allclose(a, b, atol=atol) or np.allclose(a, -b, atol=atol)


def _name(m, objtype, i):
    return mujoco.mj_id2name(m, objtype, i)


# --------------------------------------------------------------------------------- structure


def test_registry():
    assert ROBOTS["go1"] is GO1 and ROBOTS["anymal_c"] is ANYMAL_C
    # legs in the same semantic order (right-front, left-front, right-hind, left-hind) for every robot
    assert ANYMAL_C.joint_names[:3] == ("RF_HAA", "RF_HFE", "RF_KFE")
    assert [n[:2] for n in ANYMAL_C.joint_names[::3]] == ["RF", "LF", "RH", "LH"]
    assert [n[:2] for n in GO1.joint_names[::3]] == ["FR", "FL", "RR", "RL"]
    for robot in ROBOT_LIST:
        assert robot.hip_joint_ids == (0, 3, 6, 9)
        assert all(robot.joint_names[i].split("_")[1] in ("hip", "HAA") for i in robot.hip_joint_ids)


def test_bodies_and_inertials(robot_model):
    robot, m = robot_model
    sheet = SHEET[robot.name]["inertials"]
    assert m.nbody - 1 == len(sheet) == 13
    for body, (mass, ipos, iquat, inertia) in sheet.items():
        b = m.body(body)
        assert b.mass[0] == pytest.approx(mass, abs=1e-12), body
        np.testing.assert_allclose(b.ipos, ipos, atol=1e-12, err_msg=body)
        np.testing.assert_allclose(b.inertia, inertia, atol=1e-12, err_msg=body)
        assert _quat_close(b.iquat, iquat), (body, b.iquat, iquat)
    assert mujoco.mj_getTotalmass(m) == pytest.approx(robot.nominal_mass, abs=1e-6)
    for name in (robot.trunk_body, *robot.hip_bodies, *robot.thigh_bodies, *robot.calf_bodies):
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) > 0, name


def test_total_masses():
    # data sheets §9: 5.204 + 4 (0.68 + 1.009 + 0.195862) and 19.2035 + 4 (2.781 + 3.071 + 0.58842)
    assert GO1.nominal_mass == pytest.approx(12.743448, abs=1e-9)
    assert ANYMAL_C.nominal_mass == pytest.approx(44.96518, abs=1e-9)


def test_go1_tree():
    m = mujoco.MjModel.from_xml_path(GO1.mjcf_path)
    for body, (parent, pos) in GO1_TREE.items():
        b = m.body(body)
        assert _name(m, mujoco.mjtObj.mjOBJ_BODY, b.parentid[0]) == parent
        np.testing.assert_allclose(b.pos, pos, atol=1e-12, err_msg=body)
        np.testing.assert_allclose(b.quat, (1, 0, 0, 0), atol=1e-12, err_msg=body)


def test_anymal_tree_and_base_frame_axes():
    m = mujoco.MjModel.from_xml_path(ANYMAL_C.mjcf_path)
    for body, (parent, pos, quat) in ANYMAL_TREE.items():
        b = m.body(body)
        assert _name(m, mujoco.mjtObj.mjOBJ_BODY, b.parentid[0]) == parent
        np.testing.assert_allclose(b.pos, pos, atol=1e-12, err_msg=body)
        assert _quat_close(b.quat, quat), body
    # data sheet §4: in the base frame every HAA axis is +x, every HFE and KFE axis +y
    d = mujoco.MjData(m)
    d.qpos[:7] = (0, 0, 0.62, 1, 0, 0, 0)
    mujoco.mj_forward(m, d)
    for name in ANYMAL_C.joint_names:
        expect = (1, 0, 0) if name.endswith("HAA") else (0, 1, 0)
        np.testing.assert_allclose(d.xaxis[m.joint(name).id], expect, atol=1e-5, err_msg=name)
    # data sheet §9: feet at (+-0.44775, +-0.30116, -0.60047) from the base at zero joint angles
    for name in ANYMAL_C.foot_geoms:
        p = d.geom(name).xpos - d.xpos[m.body("base").id]
        np.testing.assert_allclose(np.abs(p), (0.44775, 0.30116, 0.60047), atol=2e-5, err_msg=name)


def test_joints(robot_model):
    robot, m = robot_model
    sheet = SHEET[robot.name]
    assert m.njnt == 13 and m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert m.nq == 19 and m.nv == 18
    for name, (axis, rng) in sheet["joints"].items():
        j = m.joint(name)
        assert j.type[0] == mujoco.mjtJoint.mjJNT_HINGE
        np.testing.assert_allclose(j.axis, axis, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(j.range, rng, atol=1e-12, err_msg=name)
        assert j.limited[0] == 1, name
        np.testing.assert_allclose(j.pos, 0, atol=1e-12, err_msg=name)
    # joint order in qpos = actuator order = robot.joint_names
    qadr = [m.joint(n).qposadr[0] for n in robot.joint_names]
    assert qadr == list(range(7, 19))
    np.testing.assert_allclose(m.jnt_range[1:, 0], robot.joint_lower, atol=1e-12)
    np.testing.assert_allclose(m.jnt_range[1:, 1], robot.joint_upper, atol=1e-12)
    # explicit PD law in egait: no joint damping or friction; armature per the model's comment
    np.testing.assert_array_equal(m.dof_damping, 0.0)
    np.testing.assert_array_equal(m.dof_frictionloss, 0.0)
    np.testing.assert_allclose(m.dof_armature[6:], sheet["armature"], atol=1e-12)
    np.testing.assert_array_equal(m.dof_armature[:6], 0.0)


def test_actuators(robot_model):
    robot, m = robot_model
    assert m.nu == 12
    joints = [_name(m, mujoco.mjtObj.mjOBJ_JOINT, m.actuator_trnid[i, 0]) for i in range(m.nu)]
    assert tuple(joints) == robot.joint_names
    names = [_name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(m.nu)]
    if robot.name == "go1":
        assert names == [n.removesuffix("_joint") for n in GO1.joint_names]
    else:
        assert tuple(names) == ANYMAL_C.joint_names
    # torque motors: ctrl = joint torque
    np.testing.assert_array_equal(m.actuator_trntype, mujoco.mjtTrn.mjTRN_JOINT)
    np.testing.assert_array_equal(m.actuator_gaintype, mujoco.mjtGain.mjGAIN_FIXED)
    np.testing.assert_array_equal(m.actuator_biastype, mujoco.mjtBias.mjBIAS_NONE)
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], 1.0)
    np.testing.assert_allclose(m.actuator_gear[:, 0], 1.0)
    np.testing.assert_array_equal(m.actuator_ctrllimited, 1)
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 0], -np.array(robot.torque_limits), atol=1e-12)
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1], robot.torque_limits, atol=1e-12)
    np.testing.assert_array_equal(m.actuator_forcelimited, 0)


def test_torque_limits():
    assert GO1.torque_limits == (23.7, 23.7, 35.55) * 4
    assert ANYMAL_C.torque_limits == (80.0,) * 12
    assert ANYMAL_C.velocity_limits == (20.0,) * 12


def test_feet_and_sites(robot_model):
    robot, m = robot_model
    feet = SHEET[robot.name]["feet"]
    assert set(feet) == set(robot.foot_geoms)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    for name, (body, pos, radius) in feet.items():
        g = m.geom(name)
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert _name(m, mujoco.mjtObj.mjOBJ_BODY, g.bodyid[0]) == body
        assert g.size[0] == pytest.approx(radius, abs=1e-12)
        np.testing.assert_allclose(g.pos, pos, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(g.friction, (0.8, 0.02, 0.01), atol=1e-12)
        np.testing.assert_allclose(g.solimp[:3], FOOT_SOLIMP[robot.name], atol=1e-12)
        assert g.priority[0] == 1 and g.condim[0] == 3 and g.group[0] == 3
        # a foot site of the same name at the foot centre
        np.testing.assert_allclose(d.site(name).xpos, d.geom(name).xpos, atol=1e-12)
    # the IMU site sits at the trunk origin with the trunk's axes
    s = m.site("imu")
    assert _name(m, mujoco.mjtObj.mjOBJ_BODY, s.bodyid[0]) == robot.trunk_body
    np.testing.assert_allclose(s.pos, 0, atol=1e-12)
    assert _quat_close(s.quat, (1, 0, 0, 0))
    assert m.nsensor == 0  # sensors would cost time in every MJX step
    assert m.nmesh == 0 and m.nhfield == 0
    assert m.camera("track").bodyid[0] == m.body(robot.trunk_body).id


def test_collision_pairs_only_feet_and_floor(robot_model):
    robot, m = robot_model
    floor = m.geom("floor").id
    feet = {m.geom(n).id for n in robot.foot_geoms}
    assert m.geom_contype[floor] == 1 and m.geom_conaffinity[floor] == 1
    for i in range(m.ngeom):
        if i in feet:
            assert (m.geom_contype[i], m.geom_conaffinity[i]) == (1, 0)
        elif i != floor:
            assert (m.geom_contype[i], m.geom_conaffinity[i]) == (0, 0), _name(m, mujoco.mjtObj.mjOBJ_GEOM, i)
            assert m.geom_group[i] == 3
    assert m.npair == 0
    possible = set()
    for i in range(m.ngeom):
        for j in range(i + 1, m.ngeom):
            if (m.geom_contype[i] & m.geom_conaffinity[j]) or (m.geom_contype[j] & m.geom_conaffinity[i]):
                possible.add(frozenset((i, j)))
    assert possible == {frozenset((f, floor)) for f in feet}


def test_keyframe_home(robot_model):
    robot, m = robot_model
    key = m.key("home")
    np.testing.assert_allclose(key.qpos[:3], (0, 0, robot.init_height), atol=1e-12)
    np.testing.assert_allclose(key.qpos[3:7], (1, 0, 0, 0), atol=1e-12)
    np.testing.assert_allclose(key.qpos[7:], robot.default_pose, atol=1e-12)
    # feet 1-2.5 cm above the floor in the default pose at init_height
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, key.id)
    mujoco.mj_forward(m, d)
    clearance = [d.geom(n).xpos[2] - m.geom(n).size[0] for n in robot.foot_geoms]
    assert all(0.01 <= c <= 0.025 for c in clearance), clearance
    assert d.ncon == 0


def test_default_poses():
    assert GO1.default_pose == (-0.1, 0.8, -1.5, 0.1, 0.8, -1.5, -0.1, 1.0, -1.5, 0.1, 1.0, -1.5)
    assert ANYMAL_C.default_pose == (0.0, 0.4, -0.8, 0.0, 0.4, -0.8, 0.0, -0.4, 0.8, 0.0, -0.4, 0.8)
    assert (ANYMAL_C.kp, ANYMAL_C.kd, ANYMAL_C.action_scale, ANYMAL_C.hip_scale) == (80.0, 2.0, 0.5, 1.0)


def test_scene_options(robot_model):
    robot, m = robot_model
    assert m.opt.timestep == 0.005
    assert m.opt.iterations == 1 and m.opt.ls_iterations == 5
    assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    assert m.opt.impratio == 100


def test_no_external_files():
    for robot in ROBOT_LIST:
        scene = open(robot.mjcf_path).read()
        included = re.findall(r'<include\s+file="([^"]+)"', scene)
        assert included == [f"{robot.name}.xml"]
        for text in (scene, open(os.path.join(ASSETS_DIR, included[0])).read()):
            body = re.sub(r"<!--.*?-->", "", text, flags=re.S)
            assert "<mesh" not in body and "<sensor" not in body
            assert len(re.findall(r'\bfile="', body)) == (1 if text is scene else 0)
        # the robot file loads on its own as well
        m = mujoco.MjModel.from_xml_path(os.path.join(ASSETS_DIR, included[0]))
        assert m.nu == 12


def test_mjx_model_matches_the_data_sheet(robot_model):
    """The MJX copy of the model carries the data sheet's masses, inertias, joint limits and
    torque limits."""
    robot, m = robot_model
    mx = mjx.put_model(m)
    sheet = SHEET[robot.name]["inertials"]
    masses = {_name(m, mujoco.mjtObj.mjOBJ_BODY, i): float(mx.body_mass[i]) for i in range(1, m.nbody)}
    assert masses == pytest.approx({body: v[0] for body, v in sheet.items()}, abs=1e-5)
    assert float(np.sum(mx.body_mass)) == pytest.approx(robot.nominal_mass, abs=1e-4)
    np.testing.assert_allclose(mx.body_inertia, m.body_inertia, rtol=1e-6)
    np.testing.assert_allclose(mx.jnt_range[1:], np.stack([robot.joint_lower, robot.joint_upper], 1), atol=1e-6)
    np.testing.assert_allclose(mx.actuator_ctrlrange[:, 1], robot.torque_limits, atol=1e-5)
    np.testing.assert_allclose(mx.dof_armature, m.dof_armature, atol=1e-7)
    assert float(mx.opt.timestep) == pytest.approx(m.opt.timestep, rel=1e-6)


def test_mjx_kinematics_match_c_mujoco():
    """MJX forward kinematics of the Go1 (the robot that is trained) puts every body and foot
    where C MuJoCo does (one compile, about 3 s on CPU)."""
    robot, m = GO1, mujoco.MjModel.from_xml_path(GO1.mjcf_path)
    mx = mjx.put_model(m)
    # a bent pose off the keyframe, tilted and shifted: world poses of bodies and feet agree
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    d.qpos[:7] = (0.3, -0.2, robot.init_height, np.cos(0.2), 0.1, np.sin(0.2), 0.05)
    d.qpos[3:7] /= np.linalg.norm(d.qpos[3:7])
    d.qpos[7:] += 0.2 * np.sin(np.arange(12.0))
    mujoco.mj_kinematics(m, d)
    dx = jax.jit(mjx.kinematics)(mx, mjx.put_data(m, d))
    np.testing.assert_allclose(dx.xpos, d.xpos, atol=1e-5)
    assert all(_quat_close(a, b, atol=1e-5) for a, b in zip(np.asarray(dx.xquat), d.xquat))
    feet = [m.geom(n).id for n in robot.foot_geoms]
    np.testing.assert_allclose(np.asarray(dx.geom_xpos)[feet], d.geom_xpos[feet], atol=1e-5)
    # and the feet moved with the joints: not the keyframe's positions
    home = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, home, m.key("home").id)
    mujoco.mj_kinematics(m, home)
    assert np.abs(d.geom_xpos[feet] - home.geom_xpos[feet]).max() > 0.02


# ----------------------------------------------------------------------------------- physics


def test_pd_stand(robot_model):
    """2 s from keyframe "home" holding the default pose with the explicit, clipped PD law."""
    robot, m = robot_model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    q0 = np.array(robot.default_pose)
    lim = np.array(robot.torque_limits)
    trunk = m.body(robot.trunk_body).id
    for _ in range(400):
        d.ctrl[:] = np.clip(robot.kp * (q0 - d.qpos[7:]) - robot.kd * d.qvel[6:], -lim, lim)
        mujoco.mj_step(m, d)
        assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
    lo, hi = SETTLE_BAND[robot.name]
    assert lo < d.qpos[2] < hi, d.qpos[2]
    gravity_z = -d.xmat[trunk].reshape(3, 3)[2, 2]  # z of R^T (0, 0, -1)
    assert gravity_z < -0.95
    assert np.abs(d.qvel[:3]).max() < 0.1  # at rest, not falling
    # only the feet carry the robot
    feet = {m.geom(n).id for n in robot.foot_geoms}
    assert d.ncon == 4
    assert {int(d.contact.geom[i][j]) for i in range(d.ncon) for j in range(2)} == feet | {m.geom("floor").id}
