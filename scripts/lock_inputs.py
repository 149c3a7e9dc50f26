"""Print the sha256 of what the locks are made from: pyproject.toml's requirements and Python range.

scripts/lock.sh writes it into both locks; tests/test_lock.py compares it offline, so an edit of
the dependencies that was not followed by `bash scripts/lock.sh` fails the suite.
"""

from __future__ import annotations

import hashlib
import json
import sys
import tomllib
from pathlib import Path


def lock_inputs(pyproject: Path) -> str:
    """sha256 hex of the dependency tables of `pyproject` (formatting and comments ignored)."""
    project = tomllib.loads(pyproject.read_text())["project"]
    inputs = {key: project.get(key) for key in ("requires-python", "dependencies", "optional-dependencies")}
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


if __name__ == "__main__":
    root = Path(__file__).resolve().parents[1]
    sys.stdout.write(lock_inputs(Path(sys.argv[1]) if len(sys.argv) > 1 else root / "pyproject.toml") + "\n")
