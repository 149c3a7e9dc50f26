"""Painting resolution in the web UI (real `taskgrasp serve`, real Chromium): a coarse mesh gets a
highlighted hint, the no-grasp message blames the long stay-out faces, and Subdivide loads a finer
mesh with the painting carried over."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from test_subdivide import TIP_X, coarse_tweezers

from .test_frontend import JOB_TIMEOUT_MS, canonical_mesh, open_card

pytestmark = [pytest.mark.e2e, pytest.mark.slow]


def tweezers_stl_mm() -> bytes:
    """The 44-face tweezers of the core tests (tip triangles 120 mm long), binary STL in mm."""
    mesh = coarse_tweezers()
    mesh.apply_scale(1000)
    return mesh.export(file_type="stl")


def wait_for_mesh(page, mesh_id: str) -> None:
    page.wait_for_function(f"window.taskgrasp.state.mesh && window.taskgrasp.state.mesh.id === '{mesh_id}'"
                           f" && window.taskgrasp.brush.isStay.length === window.taskgrasp.state.mesh.faces")


STATUS = "document.querySelector('[data-testid=job-status]').textContent"
MESSAGE = "document.querySelector('[data-testid=message]').textContent"


def compute(page) -> str:
    """Click Compute, wait for the job to end; its status text."""
    page.click("[data-testid=compute]")
    page.wait_for_function(f"/queued|running|succeeded|failed/.test({STATUS})")
    page.wait_for_function(f"/succeeded|failed|canceled/.test({STATUS})", timeout=JOB_TIMEOUT_MS)
    return page.text_content("[data-testid=job-status]")


def test_a_coarse_mesh_is_flagged_subdivided_and_its_painting_carried_over(ui):
    page, server = ui.page, ui.server
    hint = page.locator("[data-testid=paint-resolution-hint]")
    page.select_option("[data-testid=units]", "mm")
    with page.expect_response(lambda r: r.url.endswith("/v1/meshes") and r.request.method == "POST") as up:
        page.set_input_files("[data-testid=mesh-file]", files=[
            {"name": "tweezers.stl", "mimeType": "model/stl", "buffer": tweezers_stl_mm()}])
    coarse_info = up.value.json()
    assert coarse_info["faces"] == 44
    wait_for_mesh(page, coarse_info["id"])
    coarse = canonical_mesh(server, coarse_info["id"])

    # --- the hint: faces far longer than the 22 mm pad of the default gripper --------------------
    hint.wait_for(state="visible")
    assert "Faces up to 120 mm long, longer than the 22 mm gripper pad" in hint.text_content()
    assert "coarse" in page.get_attribute("[data-testid=paint-resolution]", "class")
    assert page.input_value("[data-testid=max-edge]") == "5"  # a quarter of the pad, rounded down
    assert page.locator("[data-testid=subdivide]").is_enabled()

    # --- paint "the tips" on the coarse mesh: the faces reaching them run the arms' length ---------
    tips = np.flatnonzero((coarse.triangles[:, :, 0] > TIP_X).any(axis=1)).tolist()
    page.evaluate(f"window.taskgrasp.brush.setFaces({tips})")
    open_card(page, "Sampling")
    page.fill("[data-testid=sampling-num-grasps]", "10")
    page.fill("[data-testid=robustness-num-perturbations]", "10")
    assert "succeeded" in compute(page)
    page.wait_for_function(f"/No grasp satisfies/.test({MESSAGE})")
    message = page.text_content("[data-testid=message]")
    assert "the stay-out faces are up to 120 mm long" in message
    assert "subdivide the mesh to paint finer (upload with max_edge_mm=5" in message
    assert "wider gripper" not in message
    shot = ui.shot("09-coarse-mesh-hint")
    page.locator("[data-testid=paint-resolution]").screenshot(path=str(shot.with_name("09-coarse-mesh-hint-card.png")))

    # --- subdivide: a new mesh, more faces, the hint gone, the painting carried over ---------------
    page.fill("[data-testid=max-edge]", "5")
    with page.expect_response(lambda r: r.url.endswith("/subdivide") and r.request.method == "POST") as sub:
        page.click("[data-testid=subdivide]")
    assert sub.value.status in (200, 201), sub.value.text()
    fine_info = sub.value.json()
    assert fine_info["id"] != coarse_info["id"]
    assert fine_info["faces"] > 10 * 44 and fine_info["subdivided_from"] == 44
    wait_for_mesh(page, fine_info["id"])
    facts = page.text_content("[data-testid=mesh-info]")
    assert f"faces{fine_info['faces']:,}" in facts and "from 44 faces, max edge 5 mm" in facts
    assert page.evaluate("window.taskgrasp.viewer.nFaces") == fine_info["faces"]
    hint.wait_for(state="hidden")
    assert "coarse" not in page.get_attribute("[data-testid=paint-resolution]", "class")
    fine = canonical_mesh(server, fine_info["id"])
    _, distance, parent = trimesh.proximity.closest_point(coarse, fine.triangles_center)
    assert distance.max() < 1e-9
    expected = np.flatnonzero(np.isin(parent, tips)).tolist()
    assert page.evaluate("window.taskgrasp.brush.faces()") == expected
    assert page.text_content("[data-testid=stay-count]") == f"{len(expected)} faces"
    assert "stay-out faces carried over" in page.text_content("[data-testid=message]")
    ui.shot("10-subdivided-painting-carried-over")

    # --- now the tips alone can be painted, and grasps are found off them --------------------------
    near_tips = np.flatnonzero(fine.triangles_center[:, 0] > TIP_X).tolist()
    page.evaluate(f"window.taskgrasp.brush.setFaces({near_tips})")
    with page.expect_response(lambda r: r.url.endswith("/v1/jobs") and r.request.method == "POST") as job:
        status = compute(page)
    assert "succeeded" in status, page.text_content("[data-testid=message]")
    assert job.value.request.post_data_json["mesh_id"] == fine_info["id"]
    result = server.client.get(f"/v1/jobs/{job.value.json()['id']}/result").json()
    assert result["grasps"]
    assert not set(near_tips) & {f for g in result["grasps"] for f in g["contact_faces"]}
    page.wait_for_function(f"document.querySelector('[data-testid=grasp-count]').textContent === "
                           f"'{len(result['grasps'])}'")
    ui.shot("11-subdivided-tips-painted-grasps")
    assert not ui.errors, ui.errors
