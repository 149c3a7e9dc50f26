"""`taskgrasp plan --format NAME`: the CLI writes an export instead of the PlanResult."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
import trimesh
import yaml

from api.cli import main


@pytest.fixture
def files(tmp_path):
    mesh = tmp_path / "part.stl"
    trimesh.creation.box(extents=(30, 40, 50)).export(mesh)  # millimetres
    task = tmp_path / "task.json"
    spec = {"sampling": {"num_grasps": 6, "seed": 1}, "robustness": {"num_perturbations": 4},
            "gripper": {"preset": "robotiq-2f85"}}
    task.write_text(json.dumps(spec))
    return mesh, task


def test_plan_writes_the_requested_export_with_its_options(files, tmp_path) -> None:
    mesh, task = files
    out = tmp_path / "grasps.yaml"
    argv = ["plan", str(mesh), "--units", "mm", "--task", str(task), "--format", "moveit", "--out", str(out),
            "--frame-id", "table", "--top", "2", "--object-pose", "0.1,0.2,0.3,0,0,0,1"]
    assert main(argv) == 0
    grasps = yaml.safe_load(out.read_text())
    assert len(grasps) == 2 and grasps[0]["grasp_pose"]["header"]["frame_id"] == "table"
    h5 = tmp_path / "grasps.h5"
    assert main(["plan", str(mesh), "--units", "mm", "--task", str(task), "--format", "acronym",
                 "--out", str(h5)]) == 0
    with h5py.File(h5, "r") as f:
        assert f["object/file"].asstr()[()] == "part.stl" and f["object/scale"][()] == 0.001
        assert f["grasps/transforms"].shape[1:] == (4, 4) and np.isfinite(f["grasps/transforms"][()]).all()


@pytest.mark.parametrize("extra", [
    ["--format", "acronym"],                          # binary to stdout
    ["--top", "3"],                                   # export option without --format
    ["--format", "csv", "--object-pose", "1,2,3"],    # not a pose
    ["--format", "csv", "--top", "0"],                # not a count
])
def test_plan_rejects_bad_export_options_before_planning(files, extra, capsys) -> None:
    mesh, task = files
    assert main(["plan", str(mesh), "--task", str(task), *extra]) == 2
    assert capsys.readouterr().out == ""
