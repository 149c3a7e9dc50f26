"""The `taskgrasp` command: `plan` (local, no server), `serve` (embedded service), `worker`."""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path

log = logging.getLogger("taskgrasp")


def _cmd_plan(args: argparse.Namespace) -> int:
    from pydantic import ValidationError
    from tqdm import tqdm

    from core import plan
    from core.errors import TaskgraspError
    from core.mesh import load_mesh
    from core.schemas import TaskSpec

    try:
        spec = TaskSpec.model_validate(json.loads(Path(args.task).read_text()) if args.task else {})
        mesh = load_mesh(args.mesh, units=args.units)
        if args.max_edge_mm is not None:
            mesh = _subdivide(mesh, args.max_edge_mm)
    except ValidationError as err:
        log.error("invalid task spec %s:\n%s", args.task, err)
        return 2
    except (TaskgraspError, OSError, json.JSONDecodeError) as err:
        log.error("%s", err)
        return 2

    layout = "{desc:<24}{percentage:3.0f}%|{bar}| {elapsed}"
    with tqdm(total=100, file=sys.stderr, unit="%", bar_format=layout) as bar:

        def progress(stage: str, fraction: float, grasps: list) -> None:
            bar.set_description_str(f"{stage} ({len(grasps)} grasps)", refresh=False)
            bar.update(round(100 * fraction) - bar.n)

        try:
            result = plan(mesh, spec, progress=progress, units=args.units)
        except TaskgraspError as err:
            log.error("%s", err)
            return 2
    for warning in result.warnings:
        log.warning("%s", warning)
    text = result.model_dump_json(indent=2)
    if args.out:
        Path(args.out).write_text(text)
        log.info("wrote %d grasps to %s", len(result.grasps), args.out)
    else:
        sys.stdout.write(text + "\n")
    return 0


def _subdivide(mesh, max_edge_mm: float):  # trimesh.Trimesh -> trimesh.Trimesh
    """``mesh`` subdivided so no edge is longer than ``max_edge_mm`` (as the upload option does)."""
    from core.errors import MeshError, SubdivisionLimitError
    from core.mesh import mesh_id, subdivide_to_max_edge

    try:
        fine = subdivide_to_max_edge(mesh, max_edge_mm / 1000)
    except SubdivisionLimitError as err:
        same = ""
        if err.fits_faces == len(mesh.faces):
            same = ": the mesh unchanged, any finer subdivision exceeds the limit"
        raise MeshError(f"--max-edge-mm {max_edge_mm:g} would subdivide the mesh's {len(mesh.faces)} faces "
                        f"into more than {err.limit} (TASKGRASP_MAX_FACES); --max-edge-mm "
                        f"{err.fits * 1000:.2g} fits ({err.fits_faces} faces{same})") from None
    log.info("subdivided %d faces into %d (--max-edge-mm %g, mesh id %s): stay_out_faces index these",
             len(mesh.faces), len(fine.faces), max_edge_mm, mesh_id(fine))
    return fine


def _positive_mm(text: str) -> float:
    """argparse type: a positive, finite length in mm."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive length in mm, not {text!r}")
    return value


def _cmd_serve(args: argparse.Namespace) -> int:
    from api.serve import serve

    return serve(host=args.host, port=args.port, workers=args.workers)


def _cmd_worker(args: argparse.Namespace) -> int:
    from worker.main import run_worker

    return run_worker(burst=args.burst)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of `taskgrasp` and its subcommands."""
    parser = argparse.ArgumentParser(prog="taskgrasp", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("plan", help="plan grasps locally for one mesh and task")
    p.add_argument("mesh", help="mesh file (STL, OBJ, PLY, OFF, GLB) or example:NAME")
    p.add_argument("--task", help="TaskSpec JSON file (default: all defaults)")
    p.add_argument("--out", help="write the PlanResult JSON here (default: stdout)")
    p.add_argument("--units", default="m", choices=["m", "cm", "mm", "in"], help="mesh file units")
    p.add_argument("--max-edge-mm", type=_positive_mm, metavar="MM",
                   help="subdivide faces until no edge is longer (paint finer; same mesh as the upload "
                        "option max_edge_mm, so the task's stay_out_faces index the subdivided mesh)")
    p.set_defaults(func=_cmd_plan)

    s = sub.add_parser("serve", help="API + web UI + workers (+ its own Redis without REDIS_URL)")
    s.add_argument("--host", default="127.0.0.1")
    s.add_argument("--port", type=int, default=8000)
    s.add_argument("--workers", type=int, default=None, help="worker processes (default: cores)")
    s.set_defaults(func=_cmd_serve)

    w = sub.add_parser("worker", help="one RQ worker on REDIS_URL")
    w.add_argument("--burst", action="store_true", help="exit when the queue is empty")
    w.set_defaults(func=_cmd_worker)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
