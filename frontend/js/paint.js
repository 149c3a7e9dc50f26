// Stay-out zone brush. A stroke paints (or erases) every face whose centroid lies within the
// brush radius of the stroke's path on the surface and whose front side faces the camera.
// Between two pointer events the brush sweeps the straight segment joining their surface
// points (a capsule), so fast drags leave no gaps.

import * as THREE from "three";

export class StayOutBrush {
  /** @param {import("./viewer.js").Viewer} viewer */
  constructor(viewer, onChange) {
    this.viewer = viewer;
    this.onChange = onChange;
    this.radius = 0.005; // m
    this.isStay = new Uint8Array(0);
    this.count = 0;
    this._last = null;
    this._cursor = makeCursor();
    viewer.overlay.add(this._cursor);
  }

  reset(nFaces) {
    this.isStay = new Uint8Array(nFaces);
    this.count = 0;
    this.viewer.paintFaces(this.isStay);
    this.onChange(this.count);
  }

  /** Face ids in the stay-out zone, ascending. */
  faces() {
    const out = [];
    for (let f = 0; f < this.isStay.length; f++) if (this.isStay[f]) out.push(f);
    return out;
  }

  setFaces(ids) {
    this.isStay.fill(0);
    for (const f of ids) if (f >= 0 && f < this.isStay.length) this.isStay[f] = 1;
    this._recount();
    this.viewer.paintFaces(this.isStay);
  }

  clear() { this.setFaces([]); }

  /**
   * The stay-out faces of a finer mesh of the same surface: every face whose centroid lies on a
   * face painted here. Call it before the viewer shows the new mesh (it uses the current one).
   * @param {number[]} vertices  the new mesh's flat vertices, metres
   * @param {number[]} faces     its flat faces
   * @returns {number[]} face ids of the new mesh, ascending
   */
  carryOver(vertices, faces) {
    const bvh = this.viewer.mesh.geometry.boundsTree;
    const reach = 1e-6 * this.viewer.size; // float32 positions: a centroid on a face is within ~1e-7 of it
    const p = new THREE.Vector3();
    const hit = {};
    const out = [];
    if (!this.count) return out;
    for (let f = 0; f < faces.length / 3; f++) {
      p.set(0, 0, 0);
      for (let c = 0; c < 3; c++) {
        const v = 3 * faces[3 * f + c];
        p.x += vertices[v] / 3; p.y += vertices[v + 1] / 3; p.z += vertices[v + 2] / 3;
      }
      if (bvh.closestPointToPoint(p, hit, 0, reach) && hit.distance <= reach && this.isStay[hit.faceIndex]) out.push(f);
    }
    return out;
  }

  invert() {
    for (let f = 0; f < this.isStay.length; f++) this.isStay[f] ^= 1;
    this._recount();
    this.viewer.paintFaces(this.isStay);
  }

  _recount() {
    let n = 0;
    for (let f = 0; f < this.isStay.length; f++) n += this.isStay[f];
    this.count = n;
    this.onChange(n);
  }

  /** Start a stroke at a surface hit; `value` 1 paints, 0 erases. */
  begin(hit, value) {
    this._value = value;
    this._last = hit.point.clone();
    this._sweep(this._last, this._last);
  }

  /** Continue the stroke to a new hit (null: the pointer left the surface). */
  move(hit) {
    if (!hit) { this._last = null; return; }
    const from = this._last || hit.point;
    this._sweep(from, hit.point);
    this._last = hit.point.clone();
  }

  end() { this._last = null; }

  /** Show the brush ring at a hover hit (null hides it). */
  hover(hit) {
    const c = this._cursor;
    c.visible = !!hit;
    if (hit) {
      c.position.copy(hit.point);
      c.quaternion.setFromUnitVectors(new THREE.Vector3(0, 0, 1), hit.normal);
      c.scale.setScalar(this.radius);
    }
    this.viewer.requestRender();
  }

  _sweep(a, b) {
    const { viewer } = this;
    const bvh = viewer.mesh.geometry.boundsTree;
    const r = this.radius;
    const r2 = r * r;
    const cam = viewer.camera.position;
    const cen = viewer.centroids;
    const nrm = viewer.normals;
    const seg = new THREE.Box3().setFromPoints([a, b]).expandByScalar(r);
    const ab = new THREE.Vector3().subVectors(b, a);
    const len2 = ab.lengthSq();
    const changed = [];
    bvh.shapecast({
      intersectsBounds: (box) => box.intersectsBox(seg),
      intersectsTriangle: (_tri, f) => {
        if (this.isStay[f] === this._value) return false;
        const x = cen[3 * f], y = cen[3 * f + 1], z = cen[3 * f + 2];
        // distance from the centroid to segment ab
        let t = len2 > 0 ? ((x - a.x) * ab.x + (y - a.y) * ab.y + (z - a.z) * ab.z) / len2 : 0;
        t = Math.max(0, Math.min(1, t));
        const dx = x - (a.x + t * ab.x), dy = y - (a.y + t * ab.y), dz = z - (a.z + t * ab.z);
        if (dx * dx + dy * dy + dz * dz > r2) return false;
        // only the side the user sees
        const facing = nrm[3 * f] * (cam.x - x) + nrm[3 * f + 1] * (cam.y - y) + nrm[3 * f + 2] * (cam.z - z);
        if (facing <= 0) return false;
        this.isStay[f] = this._value;
        changed.push(f);
        return false;
      },
    });
    if (changed.length) {
      this.count += this._value ? changed.length : -changed.length;
      viewer.paintSome(changed, this.isStay);
      this.onChange(this.count);
    }
  }
}

function makeCursor() {
  const ring = new THREE.Mesh(
    new THREE.RingGeometry(0.9, 1.0, 48),
    new THREE.MeshBasicMaterial({ color: 0xffffff, transparent: true, opacity: 0.9, depthTest: false, side: THREE.DoubleSide }),
  );
  ring.renderOrder = 5;
  ring.visible = false;
  return ring;
}
