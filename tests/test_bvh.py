"""core.bvh: the compiled box-triangle test gives python-fcl's verdicts (fcl is the reference)."""

from __future__ import annotations

import fcl
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from core import bvh
from core.contacts import StayOutZone, close_jaws
from core.examples import example_task, list_examples, load_example
from core.gripper import CollisionChecker
from core.planner import build_context
from core.robust import perturb
from core.sampling import sample_candidates
from core.schemas import GripperSpec, TaskSpec

pytestmark = pytest.mark.skipif(not bvh.available(), reason="numba is not installed")

G = GripperSpec()
NAMES = [e["name"] for e in list_examples()]


def _fcl_model(triangles: np.ndarray) -> fcl.CollisionObject:
    model = fcl.BVHModel()
    model.beginModel(3 * len(triangles), len(triangles))
    model.addSubModel(triangles.reshape(-1, 3), np.arange(3 * len(triangles)).reshape(-1, 3))
    model.endModel()
    return fcl.CollisionObject(model, fcl.Transform())


def _fcl_verdicts(triangles, centres, rotations, halves) -> np.ndarray:
    target = _fcl_model(np.asarray(triangles, dtype=float))
    out = []
    for c, r, h in zip(centres, rotations, halves, strict=True):
        box = fcl.CollisionObject(fcl.Box(*(2 * h)), fcl.Transform(r, c))
        out.append(fcl.collide(box, target, fcl.CollisionRequest(), fcl.CollisionResult()) > 0)
    return np.array(out)


def _random_boxes(mesh: trimesh.Trimesh, n: int, seed: int):
    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds
    centres = rng.uniform(lo - 0.02, hi + 0.02, (n, 3))
    rotations = Rotation.random(n, random_state=seed).as_matrix()
    halves = np.exp(rng.uniform(np.log(2.5e-4), np.log(0.04), (n, 3)))
    return centres, rotations, halves


def _agree(codes: np.ndarray, reference: np.ndarray) -> None:
    assert not (reference[codes == bvh.HIT] == False).any(), "a compiled HIT that fcl calls free"  # noqa: E712
    assert not reference[codes == bvh.MISS].any(), "a compiled MISS that fcl calls a collision"


@pytest.mark.parametrize("name", NAMES)
def test_compiled_verdicts_are_fcls_on_random_boxes(name: str) -> None:
    mesh = load_example(name)
    centres, rotations, halves = _random_boxes(mesh, 600, seed=NAMES.index(name))
    codes = bvh.TriangleBVH(mesh.triangles).overlap(centres, rotations, halves)
    reference = _fcl_verdicts(mesh.triangles, centres, rotations, halves)
    _agree(codes, reference)
    assert np.count_nonzero(codes == bvh.UNSURE) <= 6  # fcl is asked about near-touching boxes only
    assert 50 < reference.sum() < 550  # both answers are exercised


def test_boxes_within_a_micrometre_of_touching_are_left_to_fcl() -> None:
    plate = trimesh.creation.box(extents=(0.1, 0.1, 0.01))  # top face at z = 0.005
    sat = bvh.TriangleBVH(plate.triangles)
    half = np.array([0.01, 0.01, 0.01])
    gaps = np.array([1e-3, 2e-6, 5e-7, 0.0, -5e-7, -2e-6, -1e-3])  # box bottom above the top face
    centres = np.column_stack([np.zeros(7), np.zeros(7), 0.005 + half[2] + gaps])
    codes = sat.overlap(centres, np.eye(3), half)
    expected = [bvh.MISS, bvh.MISS, bvh.UNSURE, bvh.UNSURE, bvh.UNSURE, bvh.HIT, bvh.HIT]
    np.testing.assert_array_equal(codes, expected)
    # tilted by 30° about X: the lowest box edge sits `gap` above the face
    tilt = Rotation.from_euler("x", 30, degrees=True).as_matrix()
    low = np.abs(tilt[2]) @ half
    codes = sat.overlap(np.column_stack([np.zeros(7), np.zeros(7), 0.005 + low + gaps]), tilt, half)
    np.testing.assert_array_equal(codes, expected)


def test_a_triangle_wholly_inside_a_box_is_a_hit_and_an_empty_set_misses() -> None:
    crumb = np.array([[[0.001, 0.0, 0.0], [0.0, 0.001, 0.0], [0.0, 0.0, 0.001]]])
    assert bvh.TriangleBVH(crumb).overlap(np.zeros((1, 3)), np.eye(3), np.full(3, 0.01))[0] == bvh.HIT
    empty = bvh.TriangleBVH(np.zeros((0, 3, 3)))
    assert empty.overlap(np.zeros((2, 3)), np.eye(3), np.ones(3)).tolist() == [bvh.MISS, bvh.MISS]


_coordinate = st.floats(-0.03, 0.03, allow_nan=False, allow_infinity=False)


@settings(max_examples=400, deadline=None)
@given(
    triangle=st.lists(st.tuples(_coordinate, _coordinate, _coordinate), min_size=3, max_size=3),
    rotvec=st.tuples(*[st.floats(-3.2, 3.2)] * 3),
    half=st.tuples(*[st.floats(1e-4, 0.03)] * 3),
)
def test_any_box_against_any_triangle_agrees_with_fcl(triangle, rotvec, half) -> None:
    tri = np.array([triangle], dtype=float)
    rotation = Rotation.from_rotvec(rotvec).as_matrix()
    code = bvh.TriangleBVH(tri).overlap(np.zeros((1, 3)), rotation, np.array(half))
    reference = _fcl_verdicts(tri, np.zeros((1, 3)), rotation[None], np.array([half]))
    _agree(code, reference)


def _grasp_like_poses(mesh: trimesh.Trimesh, n: int, seed: int) -> np.ndarray:
    """TCP poses with the closing axis along a surface normal, centred up to the half stroke inside."""
    rng = np.random.default_rng(seed)
    points, faces = trimesh.sample.sample_surface(mesh, n, seed=seed)
    x = -mesh.face_normals[faces]
    z = np.cross(x, rng.standard_normal((n, 3)))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, 0], poses[:, :3, 1], poses[:, :3, 2] = x, np.cross(z, x), z
    poses[:, :3, 3] = points + x * rng.uniform(-0.01, G.max_width / 2, n)[:, None]
    return poses


@pytest.mark.parametrize("name", NAMES)
def test_collision_checker_compiled_equals_fcl_only(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    mesh = load_example(name)
    poses = _grasp_like_poses(mesh, 500, seed=3)
    compiled = CollisionChecker(mesh, G, 0.1)
    got = compiled.collides(poses)
    monkeypatch.setattr(bvh, "available", lambda: False)
    reference = CollisionChecker(mesh, G, 0.1)
    np.testing.assert_array_equal(got, reference.collides(poses))
    assert 0 < got.sum() < len(poses)
    assert compiled.stats["fcl_calls"] <= 10 < compiled.stats["sat_boxes"]
    assert reference.stats["sat_boxes"] == 0 < reference.stats["fcl_calls"]


@pytest.mark.parametrize("name", ["spray_bottle", "tweezers", "key"])
def test_stay_out_touch_compiled_equals_fcl_only(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    mesh = load_example(name)
    spec = TaskSpec.model_validate({**example_task(name), "sampling": {"num_grasps": 20}})
    ctx = build_context(mesh, spec)
    rng = np.random.default_rng(5)
    found = sample_candidates(ctx, rng)
    assert len(found)
    noise = rng.standard_normal((len(found), 40, 13)) * 3  # wide perturbations: pads land all over
    c, a, b, *_ = perturb(found.centers, found.axes, found.approaches, noise, spec.robustness,
                          0.5, ctx.gravity, ctx.com)
    contacts = close_jaws(mesh, spec.gripper, c, a, b)
    got = ctx.stay_out.touched(contacts, a, b, spec.gripper)
    monkeypatch.setattr(bvh, "available", lambda: False)
    reference = StayOutZone(mesh, ctx.stay_out.faces).touched(contacts, a, b, spec.gripper)
    np.testing.assert_array_equal(got, reference)
    assert 0 < reference.sum() < len(reference)


def test_a_group_stops_at_its_first_hit() -> None:
    plate = bvh.TriangleBVH(trimesh.creation.box(extents=(0.1, 0.1, 0.01)).triangles)
    centres = np.array([[0, 0, 0], [0, 0, 0.5], [0, 0, 0], [0, 0, 0.5], [0, 0, 0]], dtype=float)
    half = np.full(3, 0.01)
    each = plate.overlap(centres, np.eye(3), half)
    grouped = plate.overlap(centres, np.eye(3), half, group=np.array([0, 0, 0, 1, 1]))
    assert each.tolist() == [bvh.HIT, bvh.MISS, bvh.HIT, bvh.MISS, bvh.HIT]
    assert grouped.tolist() == [bvh.HIT, bvh.SKIPPED, bvh.SKIPPED, bvh.MISS, bvh.HIT]


def test_warm_up_compiles_every_signature_a_plan_needs() -> None:
    """A worker warms the kernels before it forks work horses: a plan must not compile more."""
    from core import plan, qp_compiled

    bvh.warm_up()
    qp_compiled.warm_up()
    kernels = [bvh._overlap, bvh._near, bvh._build, qp_compiled.fista]
    small = {"sampling": {"num_grasps": 30}, "robustness": {"num_perturbations": 20}}
    for name in NAMES:  # stay-out zones, pivots, free wrenches; 1 and 2 processes
        plan(f"example:{name}", {**example_task(name), **small}, workers=1)
        plan(f"example:{name}", small, workers=2)
    assert [len(k.signatures) for k in kernels] == [1, 1, 1, 1]


def test_kernels_compile_where_no_cache_location_is_writable(tmp_path) -> None:
    """A read-only install without a writable home still plans (compiling per process), and says so."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "NUMBA_CACHE_LOCATOR_CLASSES": "_UserProvidedCacheLocator",
           "NUMBA_CACHE_DIR": str(tmp_path / "a-file" / "cache")}
    (tmp_path / "a-file").write_text("not a directory")
    code = ("import logging; logging.basicConfig();"
            "from core import bvh; bvh.warm_up();"
            "import numpy as np; tri = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]]);"
            "print(bvh.TriangleBVH(tri).overlap(np.zeros((1, 3)), np.eye(3), np.ones(3)).tolist())")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"[{bvh.HIT}]"
    assert "numba cannot cache" in proc.stderr and "NUMBA_CACHE_DIR" in proc.stderr
