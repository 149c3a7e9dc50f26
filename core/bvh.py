"""Boxes against triangle meshes: a triangle BVH and an exact box–triangle test, compiled with numba.

`TriangleBVH` answers, for many oriented boxes at once, whether each box overlaps any triangle of
a fixed set (the object's surface, or the stay-out faces). It stands in for one python-fcl call per
box (~15 µs of Python each): one compiled call walks the BVH for every box and runs the
separating-axis test (SAT) on the triangles the walk cannot prune.

The SAT is exact up to round-off (~1e-17 m here), python-fcl's GJK up to its own tolerances (libccd
treats squared lengths below machine epsilon as zero, i.e. lengths below ~1.5e-8 m), so the two can
disagree only on boxes within a hair of touching. Each box is therefore answered as

- `MISS`: every triangle lies farther than `SURE_MARGIN_M` from the box along some separating axis;
- `HIT`: some triangle overlaps the box by more than `SURE_MARGIN_M` along every candidate axis
  (the penetration depth of a box and a triangle is attained on one of the 13 SAT axes);
- `UNSURE`: neither; the callers ask python-fcl (`TriangleBVH.fcl_overlaps`, about the few
  triangles near the box), so every verdict is the one fcl would give.

A box is ``(centre (3,), rotation (3, 3), half extents (3,))`` in the triangles' frame (metres); the
rotation's columns are the box axes. Boxes are solid: a triangle wholly inside a box overlaps it.
Without numba (an optional accelerator in the sense of `trimesh.ray`'s embree) `available()` is
false and callers use python-fcl for every box.
"""

from __future__ import annotations

import logging

import numpy as np

from core import compiled

log = logging.getLogger(__name__)

#: Answers of `TriangleBVH.overlap` (SKIPPED: not looked at, its group has a HIT already).
MISS, HIT, UNSURE, SKIPPED = 0, 1, 2, 3

#: Boxes closer than this to touching (m, along the best separating axis, or in penetration depth)
#: are UNSURE and left to python-fcl. 1 µm: 60× libccd's zero-length threshold (~1.5e-8 m), 10⁴× the
#: SAT's round-off on 0.1 m parts, and far below anything a gripper can tell apart.
SURE_MARGIN_M = 1e-6

#: Triangles per BVH leaf.
LEAF_SIZE = 4

#: A cross-product axis shorter than this fraction of its edge (edge nearly parallel to a box axis)
#: is skipped: its normalised gap would carry rounding of ~1e-16 m / this ratio, and its separation
#: is within ratio × part size (< 1e-10 m) of one of the other axes'.
PARALLEL_RATIO = 1e-9

#: Deepest BVH walk: 63 levels of Morton bits, then median splits of equal codes (≤ 60 more).
_STACK = 256


def available() -> bool:
    """Whether the compiled kernels can run (numba importable)."""
    return compiled.available()


_jit = compiled.jit


def _morton(centroid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangle order along a Z-order (Morton) curve through their centroids and the sorted codes."""
    lo = centroid.min(axis=0)
    span = np.maximum(centroid.max(axis=0) - lo, 1e-300)
    cell = np.minimum((centroid - lo) / span * 2**21, 2**21 - 1).astype(np.uint64)  # 21 bits per axis
    code = np.zeros(len(centroid), dtype=np.uint64)
    for bit in range(21):
        for axis in range(3):
            code |= ((cell[:, axis] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + axis)
    order = np.argsort(code, kind="stable")
    return order, code[order]


@_jit
def _split(codes, s, e):
    """Where the Morton-sorted range [s, e) changes its highest differing bit (its median if none)."""
    first, last = codes[s], codes[e - 1]
    if first == last:
        return (s + e) // 2
    bit = np.uint64(1)
    diff = first ^ last
    while diff > np.uint64(1):  # the highest set bit of diff
        diff >>= np.uint64(1)
        bit <<= np.uint64(1)
    low, high = s, e - 1  # codes[low] has the bit clear, codes[high] has it set
    while high - low > 1:
        mid = (low + high) // 2
        if codes[mid] & bit:
            high = mid
        else:
            low = mid
    return high


@_jit
def _build(tri_lo, tri_hi, codes, leaf_size):
    """BVH over triangle boxes in Morton order; each node splits its range where its codes' highest
    differing bit changes (a linear BVH: nodes are octree-like cells, tight around their triangles).

    Returns the node arrays: bounds lo, hi (k, 3), children left, right (k,) (-1 at leaves), and
    each leaf's range start, count (k,).
    """
    m = tri_lo.shape[0]
    cap = 2 * m + 1
    lo = np.empty((cap, 3))
    hi = np.empty((cap, 3))
    left = np.full(cap, -1, np.int64)
    right = np.full(cap, -1, np.int64)
    start = np.zeros(cap, np.int64)
    count = np.zeros(cap, np.int64)
    stack_node = np.empty(_STACK, np.int64)
    stack_s = np.empty(_STACK, np.int64)
    stack_e = np.empty(_STACK, np.int64)
    stack_node[0], stack_s[0], stack_e[0] = 0, 0, m
    depth, nodes = 1, 1
    while depth > 0:
        depth -= 1
        node, s, e = stack_node[depth], stack_s[depth], stack_e[depth]
        for k in range(3):
            lo[node, k] = np.inf
            hi[node, k] = -np.inf
        for t in range(s, e):
            for k in range(3):
                lo[node, k] = min(lo[node, k], tri_lo[t, k])
                hi[node, k] = max(hi[node, k], tri_hi[t, k])
        if e - s <= leaf_size:
            start[node], count[node] = s, e - s
            continue
        mid = _split(codes, s, e)
        left[node], right[node] = nodes, nodes + 1
        stack_node[depth], stack_s[depth], stack_e[depth] = nodes + 1, mid, e
        stack_node[depth + 1], stack_s[depth + 1], stack_e[depth + 1] = nodes, s, mid
        depth += 2
        nodes += 2
    return lo[:nodes].copy(), hi[:nodes].copy(), left[:nodes].copy(), right[:nodes].copy(), \
        start[:nodes].copy(), count[:nodes].copy()


@_jit
def _axis_gap(a0, a1, a2, v, h, length):
    """Gap between the triangle (rows of v, box frame) and the box along axis a (|a| = length)."""
    p0 = a0 * v[0, 0] + a1 * v[0, 1] + a2 * v[0, 2]
    p1 = a0 * v[1, 0] + a1 * v[1, 1] + a2 * v[1, 2]
    p2 = a0 * v[2, 0] + a1 * v[2, 1] + a2 * v[2, 2]
    r = h[0] * abs(a0) + h[1] * abs(a1) + h[2] * abs(a2)
    low = min(p0, min(p1, p2))
    high = max(p0, max(p1, p2))
    return max(low - r, -r - high) / length


@_jit
def _triangle_gap(tri, c, R, h, margin):
    """Largest gap over the SAT axes (> 0: separated by it; ≤ 0: minus the penetration depth).

    Returns as soon as a gap exceeds `margin` (separation is then certain).
    """
    v = np.empty((3, 3))
    for i in range(3):
        d0, d1, d2 = tri[i, 0] - c[0], tri[i, 1] - c[1], tri[i, 2] - c[2]
        for k in range(3):
            v[i, k] = d0 * R[0, k] + d1 * R[1, k] + d2 * R[2, k]
    best = -np.inf
    for k in range(3):  # the box's face normals
        low = min(v[0, k], min(v[1, k], v[2, k]))
        high = max(v[0, k], max(v[1, k], v[2, k]))
        best = max(best, max(low - h[k], -h[k] - high))
    if best > margin:
        return best
    e = np.empty((3, 3))
    for k in range(3):
        e[0, k] = v[1, k] - v[0, k]
        e[1, k] = v[2, k] - v[1, k]
        e[2, k] = v[0, k] - v[2, k]
    n0 = e[0, 1] * e[1, 2] - e[0, 2] * e[1, 1]  # the triangle's normal
    n1 = e[0, 2] * e[1, 0] - e[0, 0] * e[1, 2]
    n2 = e[0, 0] * e[1, 1] - e[0, 1] * e[1, 0]
    length = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    if length > 0.0:
        best = max(best, _axis_gap(n0, n1, n2, v, h, length))
        if best > margin:
            return best
    for i in range(3):  # edge × box axis: (e × x̂, e × ŷ, e × ẑ)
        x, y, z = e[i, 0], e[i, 1], e[i, 2]
        edge = np.sqrt(x * x + y * y + z * z)
        floor = PARALLEL_RATIO * edge
        length = np.sqrt(y * y + z * z)
        if length > floor and length > 0.0:
            best = max(best, _axis_gap(0.0, z, -y, v, h, length))
        length = np.sqrt(x * x + z * z)
        if length > floor and length > 0.0:
            best = max(best, _axis_gap(-z, 0.0, x, v, h, length))
        length = np.sqrt(x * x + y * y)
        if length > floor and length > 0.0:
            best = max(best, _axis_gap(y, -x, 0.0, v, h, length))
        if best > margin:
            return best
    return best


@_jit
def _node_apart(lo, hi, c, R, h, ext, margin):
    """The node's bounds are farther than `margin` from the box along one of the 15 SAT axes.

    World axes, the box's axes, and their cross products (the long thin palm corridor passes close
    by many nodes that only a cross-product axis separates from it).
    """
    for i in range(3):
        if lo[i] - margin > c[i] + ext[i] or hi[i] + margin < c[i] - ext[i]:
            return True
    t = np.empty(3)
    e = np.empty(3)
    for i in range(3):
        t[i] = 0.5 * (lo[i] + hi[i]) - c[i]
        e[i] = 0.5 * (hi[i] - lo[i])
    for k in range(3):
        d = R[0, k] * t[0] + R[1, k] * t[1] + R[2, k] * t[2]
        r = h[k] + margin + abs(R[0, k]) * e[0] + abs(R[1, k]) * e[1] + abs(R[2, k]) * e[2]
        if abs(d) > r:
            return True
    for i in range(3):  # axis (world i) × (box k); |axis| ≤ 1, so `margin` unscaled is conservative
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for k in range(3):
            k1, k2 = (k + 1) % 3, (k + 2) % 3
            d = t[i2] * R[i1, k] - t[i1] * R[i2, k]
            r = (e[i1] * abs(R[i2, k]) + e[i2] * abs(R[i1, k]) + h[k1] * abs(R[i, k2]) + h[k2] * abs(R[i, k1])
                 + margin)
            if abs(d) > r:
                return True
    return False


@_jit
def _extents(R, h, ext):
    """Half extents of the box's axis-aligned bounds, into `ext`."""
    for i in range(3):
        ext[i] = abs(R[i, 0]) * h[0] + abs(R[i, 1]) * h[1] + abs(R[i, 2]) * h[2]


@_jit
def _near(c, R, h, tris, lo, hi, left, right, start, count, margin, out):
    """Indices of the triangles not certainly apart from one box (gap ≤ margin), into out; their count."""
    stack = np.empty(_STACK, np.int64)
    ext = np.empty(3)
    _extents(R, h, ext)
    found = 0
    stack[0] = 0
    depth = 1
    while depth > 0:
        depth -= 1
        node = stack[depth]
        if _node_apart(lo[node], hi[node], c, R, h, ext, margin):
            continue
        if left[node] < 0:
            for t in range(start[node], start[node] + count[node]):
                if _triangle_gap(tris[t], c, R, h, margin) <= margin:
                    out[found] = t
                    found += 1
        else:
            stack[depth] = right[node]
            stack[depth + 1] = left[node]
            depth += 2
    return found


@_jit
def _overlap(centres, rotations, halves, group, tris, lo, hi, left, right, start, count, margin, out):
    """MISS / HIT / UNSURE of every box against the triangles (see the module docstring).

    Boxes come in groups (ascending `group`); once a box of a group is a HIT, the group's later
    boxes are SKIPPED.
    """
    stack = np.empty(_STACK, np.int64)
    ext = np.empty(3)
    hit_group = -1
    for b in range(centres.shape[0]):
        if group[b] == hit_group:
            out[b] = SKIPPED
            continue
        c, R, h = centres[b], rotations[b], halves[b]
        _extents(R, h, ext)
        code = MISS
        stack[0] = 0
        depth = 1
        while depth > 0 and code != HIT:
            depth -= 1
            node = stack[depth]
            if _node_apart(lo[node], hi[node], c, R, h, ext, margin):
                continue
            if left[node] < 0:
                for t in range(start[node], start[node] + count[node]):
                    gap = _triangle_gap(tris[t], c, R, h, margin)
                    if gap < -margin:
                        code = HIT
                        break
                    if gap <= margin:
                        code = UNSURE
            else:
                stack[depth] = right[node]
                stack[depth + 1] = left[node]
                depth += 2
        out[b] = code
        if code == HIT:
            hit_group = group[b]


def _plain(array: np.ndarray, dtype: type = np.float64) -> np.ndarray:
    """`array` as a C-contiguous, writable array of `dtype` (a copy only where needed)."""
    return np.require(array, dtype=dtype, requirements=["C", "W"])


class TriangleBVH:
    """A fixed set of triangles, ready for `overlap` queries.

    Parameters
    ----------
    triangles : (m, 3, 3) float
        Triangle corners, metres.
    """

    def __init__(self, triangles: np.ndarray) -> None:
        if not available():
            raise RuntimeError("TriangleBVH needs numba; check available() first")
        tris = np.ascontiguousarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
        order, codes = np.zeros(0, np.int64), np.zeros(0, np.uint64)
        if len(tris):
            order, codes = _morton(tris.mean(axis=1))
        self._tris = np.ascontiguousarray(tris[order])
        self._nodes = _build(self._tris.min(axis=1), self._tris.max(axis=1), codes, LEAF_SIZE)

    def overlap(
        self, centres: np.ndarray, rotations: np.ndarray, halves: np.ndarray, group: np.ndarray | None = None
    ) -> np.ndarray:
        """Overlap of n solid boxes with the triangles.

        Parameters
        ----------
        centres : (n, 3) float
            Box centres, metres.
        rotations : (n, 3, 3) float
            Box axes as columns (orthonormal).
        halves : (n, 3) or (3,) float
            Half extents along the box axes, metres.
        group : (n,) int, optional
            Ascending group of each box (e.g. the pose of a gripper box) when only whether some
            box of a group overlaps matters: after a group's first HIT its other boxes are SKIPPED.

        Returns
        -------
        (n,) int8
            `MISS`, `HIT`, `UNSURE` or `SKIPPED` per box.
        """
        # C-contiguous and writable, whatever the caller passed: one compiled signature for all
        centres = _plain(np.asarray(centres, dtype=np.float64).reshape(-1, 3))
        n = len(centres)
        rotations = _plain(np.broadcast_to(rotations, (n, 3, 3)))
        halves = _plain(np.broadcast_to(halves, (n, 3)))
        group = np.arange(n) if group is None else _plain(group, np.int64)
        out = np.empty(n, np.int8)
        if n and len(self._tris):
            _overlap(centres, rotations, halves, group, self._tris, *self._nodes, SURE_MARGIN_M, out)
        else:
            out[:] = MISS
        return out


    def fcl_overlaps(self, centre: np.ndarray, rotation: np.ndarray, half: np.ndarray) -> bool:
        """python-fcl's verdict for one box, asked about the triangles not certainly apart from it.

        fcl's answer for a mesh is whether any of its triangles meets the box; a triangle farther
        than `SURE_MARGIN_M` along a separating axis is one fcl also finds apart (the premise of
        `MISS`), so the answer over the near triangles is fcl's answer over all of them, for the
        cost of a tiny model instead of a BVH of the whole mesh.
        """
        import fcl

        c, R, h = _plain(centre), _plain(rotation), _plain(half)
        index = np.empty(len(self._tris), np.int64)
        found = _near(c, R, h, self._tris, *self._nodes, SURE_MARGIN_M, index)
        if not found:
            return False
        near = self._tris[index[:found]]
        model = fcl.BVHModel()
        model.beginModel(3 * found, found)
        model.addSubModel(near.reshape(-1, 3), np.arange(3 * found).reshape(-1, 3))
        model.endModel()
        box = fcl.CollisionObject(fcl.Box(*(2 * h)), fcl.Transform(R, c))
        target = fcl.CollisionObject(model, fcl.Transform())
        request = fcl.CollisionRequest(num_max_contacts=1, enable_contact=False)
        return fcl.collide(box, target, request, fcl.CollisionResult()) > 0


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels now, e.g. before a worker forks."""
    if available():
        tri = np.array([[[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]] * 5)
        bvh = TriangleBVH(tri)
        bvh.overlap(np.zeros((1, 3)), np.eye(3), np.ones(3))
        bvh.fcl_overlaps(np.zeros(3), np.eye(3), np.ones(3))
