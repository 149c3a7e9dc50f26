"""Build the bundled example objects and their suggested tasks with manifold3d (offline only).

The service never runs this module: `scripts/build_examples.py` runs it once and writes what it
returns under ``core/data/examples/``, which `core.examples` serves. The tests rebuild the files
in memory and compare them with the shipped ones.

Every object is built from manifold3d primitives (extruded outlines, revolved profiles, boolean
unions), so it is watertight and consistently wound by construction. The builders work in
millimetres and scale to metres at the end. manifold3d 4.0 renamed the ``circular_segments``
keyword to ``quality``; the segment counts are passed positionally, which both 3.x and 4.x
accept with the same meaning.

Files, per example ``NAME`` (see `render_files`)::

    NAME.ply        binary little-endian PLY: double x, y, z (metres); uchar/int triangles,
                    in the canonical face order (`core.mesh.load_mesh` keeps it)
    NAME.task.json  the suggested TaskSpec dict (no ``mesh_id``)
    manifest.json   per example: name, description, files, faces, vertices, mesh_id; and the
                    manifold3d version that built them
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version
from typing import Any

import numpy as np
import trimesh

from core.errors import TaskgraspError
from core.examples import EXAMPLES, MANIFEST, mesh_file, task_file
from core.mesh import canonicalize, mesh_id

logger = logging.getLogger(__name__)

_MM = 0.001  # builders work in millimetres


class KernelMissingError(TaskgraspError):
    """manifold3d is not installed (it is only needed to rebuild the example files)."""

    title = "Geometry kernel missing"


# --------------------------------------------------------------------------------------------
# Small manifold helpers
# --------------------------------------------------------------------------------------------


def _m3d() -> Any:
    """The manifold3d module, imported on first use."""
    try:
        import manifold3d
    except ImportError as err:
        raise KernelMissingError(
            "building the example objects needs manifold3d: pip install 'taskgrasp[examples]'"
        ) from err
    return manifold3d


def kernel_version() -> str:
    """The installed manifold3d version (``"unknown"`` without package metadata)."""
    _m3d()
    try:
        return version("manifold3d")
    except PackageNotFoundError:
        return "unknown"


def _to_trimesh(solid: Any, scale: float = _MM) -> trimesh.Trimesh:
    """A manifold3d solid as a canonical trimesh (metres)."""
    mesh = solid.to_mesh()
    vertices = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    return canonicalize(vertices, faces, scale=scale)


def _outline(points: list[tuple[float, float]]) -> Any:
    """A CrossSection from one counter-clockwise outline, mm."""
    return _m3d().CrossSection([points])


def _arc(cx: float, cy: float, r: float, a0: float, a1: float, n: int) -> list[tuple[float, float]]:
    """``n + 1`` points on a circular arc from angle ``a0`` to ``a1`` (degrees), mm."""
    t = np.radians(np.linspace(a0, a1, n + 1))
    return [(float(cx + r * np.cos(a)), float(cy + r * np.sin(a))) for a in t]


def _faces_where(mask: np.ndarray) -> list[int]:
    return [int(i) for i in np.flatnonzero(mask)]


# --------------------------------------------------------------------------------------------
# Builders (millimetres inside, metres out). Segment counts are positional (see module doc).
# --------------------------------------------------------------------------------------------


def _spray_bottle() -> trimesh.Trimesh:
    """Bottle body (Ø 70 mm) with shoulder and neck, a trigger head, nozzle along +X, trigger."""
    m3d = _m3d()
    profile = [(0, 0), (33, 0), (35, 3), (35, 165), (30, 180), (16, 193), (14, 197), (14, 215), (0, 215)]
    body = _outline([(float(x), float(y)) for x, y in profile]).revolve(48)
    head = m3d.Manifold.cube((46, 28, 38)).translate((-18, -14, 212))
    nozzle = m3d.Manifold.cylinder(28, 5, 4, 16).rotate((0, 90, 0)).translate((26, 0, 238))
    trigger = m3d.Manifold.cube((8, 14, 34)).translate((30, -7, 190))
    guard = m3d.Manifold.cube((10, 14, 6)).translate((22, -7, 212))
    return _to_trimesh(body + head + nozzle + trigger + guard)


def _spray_bottle_task(mesh: trimesh.Trimesh) -> dict:
    centroids = mesh.triangles_center / _MM
    nozzle = (centroids[:, 0] > 27) & (centroids[:, 2] > 228)
    return {
        "stay_out_faces": _faces_where(nozzle),
        "wrench": {"force": [8.0, 0.0, 0.0], "point": [0.038, 0.0, 0.205], "torque": [0, 0, 0]},
        "object": {"density": 400.0, "friction": 0.5},
    }


def _tweezers() -> trimesh.Trimesh:
    """Two 1.6 mm strips in a V, joined by a rounded back at x = 0, tips at x ≈ 120 mm."""
    back = _arc(6, 0, 6, 90, 270, 36)  # rounded back, counter-clockwise from top to bottom
    outer_bottom = [(30, -6.0), (70, -5.6), (105, -4.2), (118, -1.8), (120, -1.0)]
    inner_bottom = [(119, -0.5), (110, -2.3), (70, -4.0), (30, -4.4), (14, -3.0)]
    inner_top = [(y[0], -y[1]) for y in reversed(inner_bottom)]
    outer_top = [(y[0], -y[1]) for y in reversed(outer_bottom)]
    points = back + outer_bottom + inner_bottom + _arc(14, 0, 3, 270, 90, 12)[1:-1] + inner_top + outer_top
    strip = _outline([(float(x), float(y)) for x, y in points]).extrude(8).translate((0, 0, -4))
    return _to_trimesh(strip)


def _tweezers_task(mesh: trimesh.Trimesh) -> dict:
    centroids = mesh.triangles_center / _MM
    return {
        "stay_out_faces": _faces_where(centroids[:, 0] > 100),
        "wrench": {"force": [0.0, 0.0, -2.0], "point": [0.12, 0.0, 0.0]},
        "object": {"density": 7900.0, "friction": 0.3},
    }


def _wrench() -> trimesh.Trimesh:
    """Combination spanner: 13 mm open jaw (bolt centre x = 75 mm), ring end at x = −70 mm, 6 mm thick."""
    cs = _m3d().CrossSection
    handle = cs.square((130, 14), center=True)
    jaw_head = cs.circle(20, 64).translate((75, 0))
    slot = cs.square((30, 13), center=True).translate((90, 0)) + cs.circle(6.5, 16).translate((75, 0))
    ring_head = cs.circle(15, 64).translate((-70, 0))
    hole = cs.circle(7.5, 24).translate((-70, 0))
    outline = (handle + jaw_head + ring_head) - slot - hole
    return _to_trimesh(outline.extrude(6).translate((0, 0, -3)))


def _wrench_task(mesh: trimesh.Trimesh) -> dict:
    centroids = mesh.triangles_center / _MM
    return {
        "stay_out_faces": _faces_where(centroids[:, 0] > 55),
        "wrench": {"torque": [0.0, 0.0, 2.0], "point": [0.075, 0.0, 0.0], "pivot": True},
        "object": {"density": 7850.0, "friction": 0.4},
    }


def _screwdriver() -> trimesh.Trimesh:
    """Handle (Ø 30 mm, z 0–100 mm), ferrule, Ø 6 mm shaft, flat blade tip at z = 200 mm."""
    m3d = _m3d()
    profile = [(0, 0), (12, 0), (15, 4), (15, 90), (11, 100), (5, 104), (3, 106), (3, 186), (0, 186)]
    handle = _outline([(float(x), float(y)) for x, y in profile]).revolve(18)
    blade = m3d.CrossSection.square((6, 1.2), center=True).extrude(14, scale_top=(0.8, 0.6)).translate(
        (0, 0, 185)
    )
    return _to_trimesh(handle + blade)


def _screwdriver_task(mesh: trimesh.Trimesh) -> dict:
    centroids = mesh.triangles_center / _MM
    return {
        "stay_out_faces": _faces_where(centroids[:, 2] > 170),
        "wrench": {"torque": [0.0, 0.0, 0.5], "point": [0.0, 0.0, 0.199], "pivot": True},
        "object": {"density": 1200.0, "friction": 0.5},
    }


def _key() -> trimesh.Trimesh:
    """Flat key, 2.4 mm thick: bow (Ø 24 mm, Ø 6 mm hole) at −X, toothed blade to x ≈ 40 mm."""
    cs = _m3d().CrossSection
    bow = cs.circle(12, 64).translate((-14, 0)) - cs.circle(3, 24).translate((-20, 0))
    teeth_x = [8, 14, 20, 26, 32]
    teeth_depth = [1.5, 2.5, 1.0, 2.0, 1.5]
    edge = [(0.0, 4.0), (0.0, -4.0)]
    for x, d in zip(teeth_x, teeth_depth, strict=True):
        edge += [(x - 2.0, -4.0), (x, -4.0 + d), (x + 2.0, -4.0)]
    edge += [(38.0, -4.0), (40.0, -1.5), (40.0, 1.0), (37.0, 4.0)]
    blade = _outline(edge[1:] + edge[:1]) + cs.square((6, 10), center=True).translate((-1, 0))
    return _to_trimesh((bow + blade).extrude(2.4).translate((0, 0, -1.2)))


def _key_task(mesh: trimesh.Trimesh) -> dict:
    centroids = mesh.triangles_center / _MM
    return {
        "stay_out_faces": _faces_where(centroids[:, 0] > 0),
        "wrench": {"torque": [0.3, 0.0, 0.0], "point": [0.02, 0.0, 0.0], "pivot": True},
        "object": {"density": 8500.0, "friction": 0.4},
    }


#: Per example name: (mesh builder, task builder). Same names as `core.examples.EXAMPLES`.
BUILDERS: dict[str, tuple[Callable[[], trimesh.Trimesh], Callable[[trimesh.Trimesh], dict]]] = {
    "spray_bottle": (_spray_bottle, _spray_bottle_task),
    "tweezers": (_tweezers, _tweezers_task),
    "wrench": (_wrench, _wrench_task),
    "screwdriver": (_screwdriver, _screwdriver_task),
    "key": (_key, _key_task),
}


# --------------------------------------------------------------------------------------------
# Building and serialising
# --------------------------------------------------------------------------------------------


def build(name: str) -> tuple[trimesh.Trimesh, dict]:
    """Build one example's canonical mesh (metres) and its suggested task dict (no ``mesh_id``)."""
    make_mesh, make_task = BUILDERS[name]
    mesh = make_mesh()
    return mesh, make_task(mesh)


def ply_bytes(mesh: trimesh.Trimesh, comment: str) -> bytes:
    """A binary little-endian PLY of a triangle mesh, float64 vertices, faces in order.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        ``vertices`` (n, 3) float, metres; ``faces`` (m, 3) int.
    comment : str
        One line for the header's ``comment``.
    """
    vertices = np.ascontiguousarray(mesh.vertices, dtype="<f8")
    faces = np.asarray(mesh.faces)
    rows = np.empty(len(faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    rows["n"] = 3
    rows["v"] = faces
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"comment {comment}\n"
        f"element vertex {len(vertices)}\n"
        "property double x\nproperty double y\nproperty double z\n"
        f"element face {len(faces)}\n"
        "property list uchar int vertex_indices\nend_header\n"
    )
    return header.encode("ascii") + vertices.tobytes() + rows.tobytes()


def task_bytes(task: dict) -> bytes:
    """The task dict as the JSON file shipped (2-space indent, trailing newline)."""
    return (json.dumps(task, indent=2) + "\n").encode()


def manifest_entry(name: str, mesh: trimesh.Trimesh) -> dict[str, Any]:
    """One example's manifest record: name, description, file names, sizes and mesh id."""
    return {
        "name": name,
        "description": EXAMPLES[name].description,
        "mesh": mesh_file(name),
        "task": task_file(name),
        "faces": len(mesh.faces),
        "vertices": len(mesh.vertices),
        "mesh_id": mesh_id(mesh),
    }


def example_files(name: str, mesh: trimesh.Trimesh, task: dict) -> dict[str, bytes]:
    """One example's two files, by file name: its mesh as PLY and its task as JSON."""
    comment = f"taskgrasp example {name}, metres (scripts/build_examples.py)"
    return {mesh_file(name): ply_bytes(mesh, comment), task_file(name): task_bytes(task)}


def render_files() -> dict[str, bytes]:
    """Every file of ``core/data/examples/``, by file name, built with the installed manifold3d."""
    files: dict[str, bytes] = {}
    entries = []
    for name in EXAMPLES:
        mesh, task = build(name)
        files.update(example_files(name, mesh, task))
        entries.append(manifest_entry(name, mesh))
    manifest = {"manifold3d": kernel_version(), "examples": entries}
    files[MANIFEST] = (json.dumps(manifest, indent=2, ensure_ascii=False) + "\n").encode()
    return files
