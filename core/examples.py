"""The bundled example objects, like the paper's test set, with a suggested task each.

The meshes and tasks are package data under ``core/data/examples/``, built once by
`scripts/build_examples.py` (manifold3d, see `core.example_builders`); nothing here needs a
geometry kernel. Each mesh is read with `core.mesh.load_mesh` (file face order kept), checked
against the mesh id in ``manifest.json`` and cached. A missing or corrupt file raises
`ExampleDataError`, naming the file: the installation is broken, not the request.

Frames: each object lies with its long axis along +X (spray bottle and screwdriver stand along
+Z), origin at a natural reference point stated in its description.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import trimesh

from core.errors import ExampleDataError, MeshError
from core.mesh import load_mesh, mesh_id

#: Directory of the shipped example files.
DATA_DIR = Path(__file__).resolve().parent / "data" / "examples"
#: Name of the manifest file in `DATA_DIR`.
MANIFEST = "manifest.json"
_REINSTALL = "reinstall taskgrasp"


@dataclass(frozen=True)
class ExampleInfo:
    """One example object: its name and what it is (geometry and task are in the data files)."""

    name: str
    description: str


EXAMPLES: dict[str, ExampleInfo] = {
    e.name: e
    for e in [
        ExampleInfo(
            "spray_bottle",
            "Trigger spray bottle, 0.25 m tall, Ø 70 mm body standing on z = 0. Task: keep off the "
            "nozzle and hold the bottle against an 8 N trigger pull.",
        ),
        ExampleInfo(
            "tweezers",
            "Tweezers, 0.12 m along +X, rounded back at x = 0. Task: keep off the tips (x > 0.1 m) and "
            "press the tips down with 2 N.",
        ),
        ExampleInfo(
            "wrench",
            "Combination spanner, 0.18 m along X, 13 mm open jaw at x = 0.075 m. Task: keep off "
            "the jaw and turn the bolt with 2 N·m about +Z (pivot at the jaw).",
        ),
        ExampleInfo(
            "screwdriver",
            "Flat-blade screwdriver, 0.2 m along +Z, handle at the bottom, tip at z = 0.2 m. Task: "
            "keep off the tip and drive a screw with 0.5 N·m about +Z (pivot at the tip).",
        ),
        ExampleInfo(
            "key",
            "Flat key, 0.06 m along X, bow at −X, blade from x = 0 to 0.04 m. Task: the blade is in "
            "the lock (stay out) and the key turns with 0.3 N·m about +X (pivot in the lock).",
        ),
    ]
}


def mesh_file(name: str) -> str:
    """File name of an example's mesh in `DATA_DIR` (binary PLY, metres)."""
    return f"{name}.ply"


def task_file(name: str) -> str:
    """File name of an example's suggested task in `DATA_DIR` (JSON)."""
    return f"{name}.task.json"


# --------------------------------------------------------------------------------------------
# Reading the data files
# --------------------------------------------------------------------------------------------


def _shown(path: Path) -> str:
    """The path as a user can find it: ``core/data/examples/...`` inside the package."""
    try:
        return str(path.relative_to(Path(__file__).resolve().parent.parent))
    except ValueError:
        return str(path)


def _broken(path: Path, why: str) -> ExampleDataError:
    return ExampleDataError(f"example data file {_shown(path)} {why}: {_REINSTALL}")


def _read(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise _broken(path, "is missing") from None
    except OSError as err:
        raise _broken(path, f"cannot be read ({err.strerror or err})") from None


@cache
def _manifest(data_dir: Path) -> dict[str, dict[str, Any]]:
    """The manifest's entries by example name."""
    path = data_dir / MANIFEST
    try:
        entries = {e["name"]: e for e in json.loads(_read(path))["examples"]}
    except (ValueError, KeyError, TypeError) as err:
        raise _broken(path, f"is corrupt ({type(err).__name__}: {err})") from None
    if missing := [n for n in EXAMPLES if n not in entries]:
        raise _broken(path, f"lists no entry for {missing}")
    return entries


def _load_mesh(path: Path, entry: dict[str, Any]) -> trimesh.Trimesh:
    """An example's canonical mesh, checked against its manifest entry."""
    data = _read(path)
    try:
        mesh = load_mesh(data, file_type="ply", max_faces=int(entry["faces"]))
    except (MeshError, KeyError, TypeError, ValueError) as err:
        raise _broken(path, f"is corrupt ({err})") from None
    if mesh_id(mesh) != entry.get("mesh_id"):
        raise _broken(path, f"does not match {MANIFEST} (mesh id {mesh_id(mesh)[:12]}…, "
                            f"expected {str(entry.get('mesh_id'))[:12]}…)")
    return mesh


def _load_task(path: Path) -> dict[str, Any]:
    try:
        task = json.loads(_read(path))
    except ValueError as err:
        raise _broken(path, f"is corrupt ({err})") from None
    if not isinstance(task, dict):
        raise _broken(path, f"is corrupt (a JSON {type(task).__name__}, not an object)")
    return task


@cache
def _loaded(data_dir: Path, name: str) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Mesh and task of one example from ``data_dir``, read once per directory."""
    entry = _manifest(data_dir)[name]
    return _load_mesh(data_dir / mesh_file(name), entry), _load_task(data_dir / task_file(name))


def _example(name: str) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    if name not in EXAMPLES:
        raise MeshError(f"unknown example {name!r}; known examples: {sorted(EXAMPLES)}")
    return _loaded(DATA_DIR, name)


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def load_example(name: str) -> trimesh.Trimesh:
    """Return a copy of an example object (read from the package data once).

    Parameters
    ----------
    name : str
        One of `EXAMPLES`.

    Returns
    -------
    trimesh.Trimesh
        Canonical, watertight mesh in metres: ``vertices`` (n, 3) float64, ``faces`` (m, 3) int64.

    Raises
    ------
    MeshError
        For an unknown name; the message lists the known ones.
    ExampleDataError
        When the example's data file is missing or corrupt (the message names the file).
    """
    return _example(name)[0].copy()


def list_examples() -> list[dict]:
    """Every example as ``{"name", "description", "faces"}``, in a stable order.

    Raises
    ------
    ExampleDataError
        When an example's data file is missing or corrupt.
    """
    return [
        {"name": e.name, "description": e.description, "faces": len(_example(e.name)[0].faces)}
        for e in EXAMPLES.values()
    ]


def example_task(name: str) -> dict:
    """A suggested TaskSpec dict (without ``mesh_id``) for the paper's task on an example.

    Parameters
    ----------
    name : str
        One of `EXAMPLES`.

    Returns
    -------
    dict
        ``stay_out_faces`` (computed from the geometry when the data was built), ``wrench`` (SI
        units) and ``object``; everything else is left to the TaskSpec defaults. A fresh copy.

    Raises
    ------
    MeshError
        For an unknown name.
    ExampleDataError
        When the example's data file is missing or corrupt.
    """
    return copy.deepcopy(_example(name)[1])
