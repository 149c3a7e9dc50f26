"""The web UI warns next to the object when its size is implausible for the declared units, and
one click re-uploads the same file in the suggested units (real `taskgrasp serve`, real Chromium)."""

from __future__ import annotations

import pytest
import trimesh

pytestmark = [pytest.mark.e2e, pytest.mark.slow]


def mallet_stl_in_metres() -> bytes:
    """A 0.3 m mallet-sized box saved in metres, lightly subdivided (192 faces)."""
    mesh = trimesh.creation.box(extents=(0.3, 0.05, 0.05))
    for _ in range(2):
        mesh = mesh.subdivide()
    return mesh.export(file_type="stl")


def wait_for_mesh(page, mesh_id: str) -> None:
    """Wait until the page shows the mesh with this id."""
    page.wait_for_function(f"window.taskgrasp.state.mesh && window.taskgrasp.state.mesh.id === '{mesh_id}'")


def test_too_small_object_warns_and_reuploads_in_the_suggested_units(ui):
    page = ui.page
    notice = page.locator("[data-testid=units-warning]")
    page.select_option("[data-testid=units]", "mm")  # the page's default, said outright
    with page.expect_response(lambda r: r.url.endswith("/v1/meshes") and r.request.method == "POST") as first:
        page.set_input_files("[data-testid=mesh-file]", files=[
            {"name": "mallet.stl", "mimeType": "model/stl", "buffer": mallet_stl_in_metres()}])
    info = first.value.json()
    assert info["suggested_units"] == "m"
    wait_for_mesh(page, info["id"])
    notice.wait_for(state="visible")
    text = notice.text_content()
    assert "0.3 mm across" in text and "300 mm" in text
    mesh_info = page.text_content("[data-testid=mesh-info]")
    assert "across" not in mesh_info  # the warning is shown once, in the notice
    button = page.locator("[data-testid=units-reupload]")
    assert button.is_visible() and button.text_content() == "Re-upload in metres"
    shot = ui.shot("08-units-warning")
    notice.screenshot(path=str(shot.with_name("08-units-warning-notice.png")))

    with page.expect_response(lambda r: r.url.endswith("/v1/meshes") and r.request.method == "POST") as again:
        button.click()
    second = again.value.json()
    assert second["id"] != info["id"] and second["units"] == "m"
    assert second["filename"] == "mallet.stl" and second["faces"] == info["faces"]
    assert second["bounds"][1][0] == pytest.approx(1000 * info["bounds"][1][0])  # the same file, in m
    assert second["units_warning"] is None and second["suggested_units"] is None
    wait_for_mesh(page, second["id"])
    notice.wait_for(state="hidden")
    assert page.input_value("[data-testid=units]") == "m"
    assert "300 × 50 × 50 mm" in page.text_content("[data-testid=mesh-info]")
    assert page.evaluate("window.taskgrasp.viewer.size") == pytest.approx((0.3**2 + 2 * 0.05**2) ** 0.5)
    assert not ui.errors, ui.errors


def test_examples_show_no_units_warning(ui):
    page = ui.page
    name = ui.server.client.get("/v1/examples").json()[0]["name"]
    page.select_option("[data-testid=example-select]", name)
    page.wait_for_function("window.taskgrasp.state.mesh"
                           " && window.taskgrasp.state.mesh.filename.startsWith('example:')")
    assert page.locator("[data-testid=units-warning]").is_hidden()
