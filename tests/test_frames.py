"""Gripper frames (core/frames.py, the presets' frames): checked against the vendors' URDF chains.

The URDF numbers below are written out again from the cited files (not taken from
core/presets.py), and the chains are composed joint by joint as a URDF parser would, so the
presets' closed forms are checked against an independent forward kinematics.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh
from pydantic import ValidationError

from core import plan
from core.frames import invert, matrix_quaternion, pose_matrix, quaternion_matrix, rigid_error
from core.presets import PRESETS
from core.schemas import GripperSpec, PlanResult


def _t(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = (x, y, z)
    return out


def _rx(a: float) -> np.ndarray:
    out = np.eye(4)
    out[1:3, 1:3] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    return out


def _rz(a: float) -> np.ndarray:
    out = np.eye(4)
    out[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    return out


def _pads_2f85(q: float) -> tuple[np.ndarray, np.ndarray]:
    """Left and right inner_finger_pad frames in robotiq_arg2f_base_link, ros-industrial/robotiq
    robotiq_2f_85_gripper_visualization/urdf/robotiq_arg2f_85_model_macro.xacro."""
    def chain(root: np.ndarray) -> np.ndarray:
        return (root @ _rx(q) @ _t(0, 0.0315, -0.0041)            # finger_joint, outer_finger_joint
                @ _t(0, 0.0061, 0.0471) @ _rx(-q)                   # inner_finger_joint (mimic -1)
                @ _t(0, -0.0220203446692936, 0.03242))              # inner_finger_pad_joint
    return (chain(_t(0, -0.0306011, 0.054904) @ _rz(math.pi)),      # finger_joint rpy 0 0 pi
            chain(_t(0, 0.0306011, 0.054904)))                      # right_outer_knuckle_joint


def _pads_2f140(q: float) -> tuple[np.ndarray, np.ndarray]:
    """Same for robotiq_2f_140_gripper_visualization/urdf/robotiq_arg2f_140_model_macro.xacro."""
    knuckle = math.pi / 2 + 0.725

    def chain(root: np.ndarray) -> np.ndarray:
        return (root @ _rx(-q) @ _t(0, 0.01821998610742, 0.0260018192872234)      # axis -1 0 0
                @ _t(0, 0.0817554015893473, -0.0282203446692936) @ _rx(-0.725) @ _rx(q)
                @ _t(0, 0.0457554015893473, -0.0272203446692936))
    return (chain(_t(0, -0.030601, 0.054905) @ _rx(knuckle)),
            chain(_t(0, 0.030601, 0.054905) @ _rz(math.pi) @ _rx(knuckle)))


@pytest.mark.parametrize(("preset", "pads", "pad_thickness", "upper"), [
    ("robotiq-2f85", _pads_2f85, 0.00635, 0.8),
    ("robotiq-2f140", _pads_2f140, 0.0075, 0.7),
])
def test_robotiq_width_map_matches_the_urdf_chain(preset, pads, pad_thickness, upper) -> None:
    frames = PRESETS[preset].frames
    for q in np.linspace(0.0, upper, 17):
        left, right = pads(q)
        # the pads stay parallel to the base (four-bar), on either side of the base's Z axis
        assert np.allclose(left[:3, :3] @ right[:3, :3].T @ np.diag([-1, -1, 1]), np.eye(3), atol=1e-12)
        assert left[1, 3] < 0 < right[1, 3]
        opening = right[1, 3] - left[1, 3] - pad_thickness
        if opening < 1e-4:
            continue
        assert frames.linkage.opening(q) == pytest.approx(opening, abs=1e-12)
        assert frames.joint_positions(opening)[0, 0] == pytest.approx(q, abs=1e-9)
        tcp = frames.base_to_tcp(opening)[0]
        # TCP at the midpoint of the pad centres, X from jaw 1 (left, -Y) to jaw 2, Z = base Z
        assert tcp[:3, 3] == pytest.approx((left[:3, 3] + right[:3, 3]) / 2, abs=1e-12)
        assert tcp[:3, 0] == pytest.approx([0, 1, 0]) and tcp[:3, 2] == pytest.approx([0, 0, 1])


def test_robotiq_2f85_open_tcp_matches_graspgen_gripper_config() -> None:
    # NVlabs/GraspGen config/grippers/robotiq_2f_85.yaml: contact point (0.0461807407, ., 0.130324)
    # in the same base link (their X = our closing axis), depth 0.130324
    tcp = PRESETS["robotiq-2f85"].frames.base_to_tcp(PRESETS["robotiq-2f85"].frames.linkage.opening(0.0))
    assert tcp[0, 2, 3] == pytest.approx(0.130324, abs=1e-6)
    assert -PRESETS["robotiq-2f85"].frames.linkage.pad_centre(0.0)[0] == pytest.approx(0.0461807407, abs=1e-7)


def test_franka_fingers_open_half_the_width_each_from_the_fingertip_boxes() -> None:
    # franka_hand.xacro: finger joints at z 0.0584 along +-Y; rubber tip box 15.2 mm thick centred
    # 7.58 mm out and 45.25 mm up in each finger frame
    frames = PRESETS["franka-hand"].frames
    for width in (0.0, 0.01, 0.05, 0.0799):
        q1, q2 = frames.joint_positions(width)[0]
        left_face, right_face = q1 + 0.00758 - 0.0076, -(q2 + 0.00758 - 0.0076)
        assert left_face - right_face == pytest.approx(width, abs=1e-12)
    assert frames.base_to_tcp(0.03)[0, :3, 3] == pytest.approx([0, 0, 0.0584 + 0.04525])
    assert frames.joint_positions(0.2)[0] == pytest.approx([0.04, 0.04])  # clipped to the limit


def test_yumi_fingers_open_half_the_width_each_and_close_along_base_x() -> None:
    frames = PRESETS["abb-yumi"].frames
    assert frames.joint_positions(0.03)[0] == pytest.approx([0.015, 0.015])
    assert np.allclose(frames.base_to_tcp(0.03)[0, :3, :3], np.eye(3))


def test_quaternion_helpers_round_trip_and_fix_the_sign() -> None:
    rng = np.random.default_rng(3)
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    back = matrix_quaternion(quaternion_matrix(q))
    q[q[:, 3] < 0] *= -1
    assert np.abs(back - q).max() < 1e-12
    for m in (np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])):  # 180° turns
        assert np.allclose(quaternion_matrix(matrix_quaternion(m)), m)
    pose = pose_matrix([1, 2, 3], q[0])
    assert np.allclose(invert(pose) @ pose, np.eye(4))
    assert rigid_error(pose) is None and "rotation" in rigid_error(np.diag([1.0, 1, -1, 1]))


def _box_plan(preset: str, **gripper) -> PlanResult:
    return plan(trimesh.creation.box(extents=(0.03, 0.04, 0.05)),
                {"gripper": {"preset": preset, **gripper}, "sampling": {"num_grasps": 6, "seed": 2},
                 "robustness": {"num_perturbations": 4}})


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_every_grasp_has_its_base_link_pose(preset) -> None:
    result = _box_plan(preset)
    frames = PRESETS[preset].frames
    assert result.frames.base_link == frames.base_link and result.grasps
    for g in result.grasps:
        back = np.asarray(g.base_pose) @ frames.base_to_tcp(g.width)[0]
        assert np.allclose(back, g.pose, atol=1e-12)


def test_a_result_without_base_poses_gets_them_when_read_back() -> None:
    result = _box_plan("franka-hand")
    data = json.loads(result.model_dump_json())
    for g in data["grasps"]:
        del g["base_pose"]
    del data["frames"]
    again = PlanResult.model_validate(data)
    assert again.model_dump_json() == result.model_dump_json()


def test_custom_frames_in_the_spec_replace_the_presets() -> None:
    spec = {"base_link": "tool0", "base_to_tcp": {"translation": [0, 0, 0.2], "quaternion": [0, 0, 1, 0]},
            "finger_joints": [{"name": "jaw", "multiplier": 1.0, "lower": 0, "upper": 0.1}]}
    result = _box_plan("robotiq-2f85", **spec)
    frames = result.spec.gripper.frames
    assert frames.base_link == "tool0" and frames.joint_names == ["jaw"]
    assert result.frames.base_link == "tool0"
    g = result.grasps[0]
    expected = np.asarray(g.pose) @ invert(pose_matrix([0, 0, 0.2], [0, 0, 1, 0]))
    assert np.allclose(g.base_pose, expected)
    assert frames.joint_positions(0.03)[0, 0] == pytest.approx(0.03)


@pytest.mark.parametrize(("gripper", "words"), [
    ({"base_to_tcp": {"translation": [0, 0, 0.1], "quaternion": [0, 0, 0, 2]}}, "norm 1"),
    ({"base_to_tcp": {"translation": [0, 0, float("nan")], "quaternion": [0, 0, 0, 1]}}, "finite"),
    ({"finger_joints": [{"name": "a", "multiplier": 1, "lower": 1, "upper": 0}]}, "lower limit"),
    ({"finger_joints": [{"name": "a", "multiplier": 1, "lower": 0, "upper": 1}] * 2}, "unique"),
    ({"base_link": "has space"}, "pattern"),
])
def test_bad_custom_frames_are_rejected_with_a_reason(gripper, words) -> None:
    with pytest.raises(ValidationError, match=words):
        GripperSpec.model_validate(gripper)
