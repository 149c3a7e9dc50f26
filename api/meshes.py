"""Mesh ingestion: parse an upload (or an example), make it canonical, store it content-addressed."""

from __future__ import annotations

import json
import logging
import re
from pathlib import PurePath
from typing import Any

from api.problems import ApiError
from core.errors import MeshError
from core.settings import Settings
from worker.store import Store

log = logging.getLogger(__name__)

#: File extensions accepted by ``POST /v1/meshes`` (trimesh loaders).
MESH_EXTENSIONS = ("stl", "obj", "ply", "off", "glb")
#: Density used for the mesh info's centre of mass, kg/m³ (the job's spec may differ).
INFO_DENSITY = 1000.0
#: Longest file name kept in the mesh info, characters.
MAX_NAME_CHARS = 255


def file_type(filename: str | None) -> str:
    """The mesh format from the file name's extension; 415 problem when unsupported."""
    ext = PurePath(filename or "").suffix.lower().lstrip(".")
    if ext not in MESH_EXTENSIONS:
        raise ApiError(415, f"unsupported mesh format {ext or '(no extension)'!r} of {filename!r}; "
                       f"send one of: {', '.join('.' + e for e in MESH_EXTENSIONS)}",
                       title="Unsupported mesh format", kind="unsupported-format")
    return ext


def display_name(filename: str | None, ext: str) -> str:
    """The upload's base name, for the mesh info only (it never names a file on disk).

    Directories (``../../etc/passwd.stl``, ``C:\\x\\part.stl``) and control characters are
    dropped and the length capped, so a client shows a plain name.
    """
    name = re.split(r"[\\/]", filename or "")[-1]
    name = "".join(ch for ch in name if ch.isprintable()).strip()[-MAX_NAME_CHARS:]
    return name if name not in ("", ".", "..") else f"upload.{ext}"


def mesh_info_body(mesh: Any, mid: str, filename: str, units: str) -> dict[str, Any]:
    """The API's mesh info body of a canonical mesh."""
    from core.mesh import object_info, units_warning

    info, warnings = object_info(mesh, INFO_DENSITY, None)
    size_warning, suggested = units_warning(mesh, units)
    return {
        "id": mid,
        "filename": filename,
        "units": units,
        "faces": info.faces,
        "vertices": info.vertices,
        "watertight": info.watertight,
        "volume": info.volume,
        "bounds": [list(info.bounds[0]), list(info.bounds[1])],
        "center_of_mass": list(info.center_of_mass),
        "warnings": [*([size_warning] if size_warning else []), *warnings],
        "units_warning": size_warning,
        "suggested_units": suggested,
    }


def _store_mesh(store: Store, mesh: Any, filename: str, units: str, original: bytes,
                original_name: str) -> tuple[dict[str, Any], bool]:
    from core.mesh import mesh_id

    mid = mesh_id(mesh)
    if store.has_mesh(mid):
        return store.mesh_info(mid), False
    info = mesh_info_body(mesh, mid, filename, units)
    created = store.put_mesh(mid, mesh.vertices, mesh.faces, info, original, original_name)
    if created:
        log.info("stored mesh %s (%d faces) from %r", mid, info["faces"], filename)
    return info, created


def ingest_upload(store: Store, settings: Settings, data: bytes, filename: str | None,
                  units: str) -> tuple[dict[str, Any], bool]:
    """Validate and store an uploaded mesh file.

    Returns
    -------
    (dict, bool)
        The mesh info body, and whether the mesh was new.
    """
    from core.mesh import load_mesh

    ext = file_type(filename)
    if len(data) > settings.max_upload_bytes:
        raise ApiError(413, f"upload of {len(data)} bytes exceeds the limit of {settings.max_upload_bytes}",
                       title="Upload too large", kind="upload-too-large")
    if not data:
        raise ApiError(422, "the uploaded file is empty", title="Unusable mesh", kind="mesh")
    try:
        mesh = load_mesh(data, file_type=ext, units=units, max_faces=settings.max_faces)
    except MeshError:
        raise
    except Exception as err:  # a parser choking on garbage is the user's file, not our bug
        log.info("unreadable %s upload %r: %s: %s", ext, filename, type(err).__name__, err)
        raise MeshError(f"could not read the file as {ext.upper()}: {err}") from err
    return _store_mesh(store, mesh, display_name(filename, ext), units, data, f"original.{ext}")


def ingest_example(store: Store, name: str) -> tuple[dict[str, Any], bool]:
    """Store a bundled example mesh like an upload; 404 problem for an unknown name."""
    from core.examples import list_examples, load_example

    if name not in {e["name"] for e in list_examples()}:
        raise ApiError(404, f"no example {name!r}", kind="not-found")
    mesh = load_example(name)
    original = json.dumps({"example": name}).encode()
    return _store_mesh(store, mesh, f"example:{name}", "m", original, "original.json")
