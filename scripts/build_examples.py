#!/usr/bin/env python
"""Build the bundled example objects once and write them as package data.

    python scripts/build_examples.py            # (re)write core/data/examples/
    python scripts/build_examples.py --check    # only compare with the shipped files; exit 1 if any differ
    python scripts/build_examples.py --out DIR  # write somewhere else

Needs manifold3d (``pip install -e '.[examples]'``); the service never does. The meshes and
tasks come from `core.example_builders`; see its docstring for the file formats.

Different manifold3d releases triangulate the same solids differently (measured: 3.4.1 to 3.5.5
build the shipped files byte for byte; 3.0.0, 3.3.2 and 4.0.0 give other face orders, so other
mesh ids). A kernel other than the one in ``manifest.json`` that would change a mesh is refused
unless ``--force``: a changed mesh id orphans every saved TaskSpec that names it.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from core.example_builders import kernel_version, render_files
from core.examples import DATA_DIR, MANIFEST

log = logging.getLogger("build_examples")


def differing(files: dict[str, bytes], directory: Path) -> list[str]:
    """Names of the files whose bytes differ from (or are missing in) ``directory``."""
    return [name for name, data in files.items()
            if not (directory / name).is_file() or (directory / name).read_bytes() != data]


def built_by(directory: Path) -> str | None:
    """The manifold3d version recorded in ``directory``'s manifest (None without one)."""
    try:
        return json.loads((directory / MANIFEST).read_text())["manifold3d"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=DATA_DIR, help=f"output directory (default {DATA_DIR})")
    parser.add_argument("--check", action="store_true", help="compare only, write nothing")
    parser.add_argument("--force", action="store_true",
                        help="replace meshes built by another manifold3d version (changes their mesh ids)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)

    files = render_files()
    changed = differing(files, args.out)
    if args.check:
        for name in changed:
            log.info("differs: %s", name)
        log.info("%d of %d files differ from %s", len(changed), len(files), args.out)
        return 1 if changed else 0
    meshes = [name for name in changed if name.endswith(".ply")]
    shipped, installed = built_by(args.out), kernel_version()
    if meshes and shipped not in (None, installed) and not args.force:
        log.error("the meshes in %s were built by manifold3d %s; manifold3d %s builds %s differently, "
                  "which changes their mesh ids. Rebuild with manifold3d==%s, or pass --force.",
                  args.out, shipped, installed, ", ".join(meshes), shipped)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    for name in changed:
        (args.out / name).write_bytes(files[name])
        log.info("wrote %s (%d bytes)", args.out / name, len(files[name]))
    log.info("%s: %d files written, %d unchanged (manifold3d %s)", args.out, len(changed),
             len(files) - len(changed), installed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
