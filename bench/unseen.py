"""The benchmark's unseen objects: real meshes from simulator packages on PyPI (bench/unseen_objects.json).

Nothing of them is in the repository. Each mesh file is read from its package's wheel:

1. the installed package, when ``package==version`` is installed (e.g. after
   ``pip install --no-deps pybullet==3.2.7 robosuite==1.5.2 metaworld==3.1.1``);
2. else a wheel in the cache directory (``TASKGRASP_BENCH_WHEELS``, default
   ``~/.cache/taskgrasp/bench-wheels``);
3. else ``pip download --no-deps package==version`` into that cache (the ordinary pip client and
   its configured index; ~300 MB for the three wheels, once).

The file's sha256 must match the manifest, so every machine benchmarks the same bytes.

    python bench/unseen.py   # fetch, check and describe the set
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import json
import logging
import os
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from core.mesh import canonicalize, load_mesh

log = logging.getLogger("bench.unseen")
MANIFEST = Path(__file__).resolve().parent / "unseen_objects.json"


@dataclass
class UnseenObject:
    """One object of the set, ready to plan: mesh (metres) and its task spec (stay-out filled in)."""

    name: str
    mesh: trimesh.Trimesh
    spec: dict[str, Any]
    source: str
    description: str

    @property
    def has_task(self) -> bool:
        return bool(self.spec.get("stay_out_faces") or self.spec.get("wrench"))


def wheel_dir() -> Path:
    """Cache directory of downloaded wheels."""
    default = Path.home() / ".cache" / "taskgrasp" / "bench-wheels"
    return Path(os.environ.get("TASKGRASP_BENCH_WHEELS", default))


def _installed_file(package: str, version: str, path: str) -> bytes | None:
    """The file from an installed package of that exact version, else None (no import of it)."""
    try:
        if importlib.metadata.version(package) != version:
            return None
    except importlib.metadata.PackageNotFoundError:
        return None
    top = path.split("/", 1)[0]
    spec = importlib.util.find_spec(top)
    if spec is None or not spec.submodule_search_locations:
        return None
    file = Path(next(iter(spec.submodule_search_locations))).parent / path
    return file.read_bytes() if file.is_file() else None


def _wheel(package: str, version: str) -> Path:
    """A wheel of package==version in the cache, downloaded with pip when missing."""
    cache = wheel_dir()
    stem = package.replace("-", "_").lower()
    found = sorted(cache.glob(f"{stem}-{version}-*.whl")) if cache.is_dir() else []
    if not found:
        cache.mkdir(parents=True, exist_ok=True)
        log.info("downloading %s==%s into %s", package, version, cache)
        subprocess.run(
            [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:", "-q",
             "-d", str(cache), f"{package}=={version}"],
            check=True,
        )
        found = sorted(cache.glob(f"{stem}-{version}-*.whl"))
    if not found:
        raise FileNotFoundError(f"no wheel of {package}=={version} in {cache}")
    return found[0]


def read_source(entry: dict[str, Any]) -> bytes:
    """The mesh file's bytes as shipped, checked against the manifest's sha256."""
    data = _installed_file(entry["package"], entry["version"], entry["path"])
    if data is None:
        with zipfile.ZipFile(_wheel(entry["package"], entry["version"])) as wheel:
            data = wheel.read(entry["path"])
    digest = hashlib.sha256(data).hexdigest()
    if digest != entry["sha256"]:
        raise ValueError(f"{entry['name']}: {entry['path']} has sha256 {digest}, "
                         f"the manifest says {entry['sha256']}")
    return data


def build(entry: dict[str, Any]) -> UnseenObject:
    """Mesh (metres, file face order) and task of one manifest entry."""
    raw = load_mesh(read_source(entry), file_type=entry["path"].rsplit(".", 1)[1].lower())
    mesh = canonicalize(raw.vertices, raw.faces, scale=float(entry["scale"]))
    spec = dict(entry["task"])
    if entry.get("stay_out_box"):
        low, high = (np.asarray(b, dtype=float) for b in entry["stay_out_box"])
        centroid = mesh.triangles_center
        inside = np.all((centroid >= low) & (centroid <= high), axis=1)
        spec["stay_out_faces"] = np.flatnonzero(inside).tolist()
    source = f"{entry['package']}=={entry['version']}:{entry['path']} ×{entry['scale']:g}"
    return UnseenObject(entry["name"], mesh, spec, source, entry["description"])


def load_all() -> list[UnseenObject]:
    """Every object of the manifest, in its order."""
    entries = json.loads(MANIFEST.read_text())["objects"]
    return [build(e) for e in entries]


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    for obj in load_all():
        m, stay_out = obj.mesh, len(obj.spec.get("stay_out_faces", []))
        print(f"{obj.name:14s} {len(m.faces):6d} faces  watertight={m.is_watertight!s:5}  "
              f"extents={np.round(m.extents * 1000, 1)} mm  stay-out={stay_out}  "
              f"wrench={'yes' if obj.spec.get('wrench') else 'no'}  {obj.source}")


if __name__ == "__main__":
    main()
