// The 3-D view (three.js): obstacles as instanced low-polygon meshes, the robot's surroundings,
// the fruits, the approach lines, the tool path, and the arm's collision capsules placed from
// the service's forward kinematics. Metres, the robot's base frame, z up.

import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const COLORS = {
  background: 0xf3f5f7,
  foliage: 0x3f9a4a,
  branch: 0x7a5230,
  box: 0xc9a36b,
  surroundings: 0x8d949c,
  plane: 0xd8dce0,
  fruit: 0xf08a00,
  fruitSkipped: 0xb0a090,
  approach: 0xe05a00,
  link: 0x7f95ad,
  near: 0xf2c12e,
  within: 0xe0201c,
  closestLink: 0xe0201c,
  closestBody: 0x202020,
};

export const KIND_COLORS = {
  picking: 0x2f6fd0,
  approach: 0xe05a00,
  retreat: 0x9b4fd0,
  releasing: 0x2fa35a,
  initialization: 0x808080,
};

const NEAR_M = 0.05;  // links closer than this (and beyond the margin) shade towards yellow

// The lights: a hemisphere (sky above, ground below) and a sun.
const SKY = 0xffffff;
const GROUND = 0x8090a0;
const HEMI_INTENSITY = 1.6;
const SUN_INTENSITY = 1.8;
const SUN = new THREE.Vector3(1.5, -2, 3);

// low-polygon unit shapes shared by every instanced mesh
const SPHERE = new THREE.IcosahedronGeometry(1, 1);
const CYLINDER = new THREE.CylinderGeometry(1, 1, 1, 10, 1, true);
const BOX = new THREE.BoxGeometry(2, 2, 2);
const Y = new THREE.Vector3(0, 1, 0);

// A sphere with those lights' diffuse shading baked into its vertex colours. A sphere looks the
// same turned any way, so every instance (moved and scaled, never turned) is lit correctly by
// MeshBasicMaterial, whose fragments cost a fraction of a lit material's: what the software
// renderer spends its time on with hundreds of translucent spheres over each other.
const SHADED_SPHERE = (() => {
  const g = SPHERE.clone();
  const n = g.attributes.normal;
  const sun = SUN.clone().normalize();
  const sky = new THREE.Color(SKY);
  const ground = new THREE.Color(GROUND);
  const c = new THREE.Color();
  const colors = new Float32Array(n.count * 3);
  for (let i = 0; i < n.count; i++) {
    const nz = n.getZ(i);
    const dot = Math.max(0, n.getX(i) * sun.x + n.getY(i) * sun.y + nz * sun.z);
    c.copy(ground).lerp(sky, 0.5 * nz + 0.5).multiplyScalar(HEMI_INTENSITY)
      .add(new THREE.Color(1, 1, 1).multiplyScalar(SUN_INTENSITY * dot)).multiplyScalar(1 / Math.PI);
    colors.set([c.r, c.g, c.b], 3 * i);
  }
  g.setAttribute("color", new THREE.BufferAttribute(colors, 3));
  return g;
})();
const SHARED = [SPHERE, SHADED_SPHERE, CYLINDER, BOX];

function shaded(color, opacity = 1) {
  const m = new THREE.MeshBasicMaterial({ color, vertexColors: true });
  if (opacity < 1) {
    m.transparent = true;
    m.opacity = opacity;
    m.depthWrite = false;
  }
  return m;
}

const _m = new THREE.Matrix4();
const _p = new THREE.Vector3();
const _q = new THREE.Quaternion();
const _s = new THREE.Vector3();
const _d = new THREE.Vector3();

function v3(a) {
  return new THREE.Vector3(a[0], a[1], a[2]);
}

// position, rotation (y axis along a->b) and length of a segment a->b
function along(a, b) {
  const pa = v3(a);
  const pb = v3(b);
  _d.subVectors(pb, pa);
  const len = _d.length();
  const q = new THREE.Quaternion();
  if (len > 1e-12) q.setFromUnitVectors(Y, _d.clone().divideScalar(len));
  return { mid: pa.add(pb).multiplyScalar(0.5), q, len };
}

function dispose(group) {
  for (const child of [...group.children]) {
    group.remove(child);
    child.traverse((o) => {
      if (o.geometry && !SHARED.includes(o.geometry)) o.geometry.dispose();
      if (o.material) o.material.dispose();
    });
  }
}

function lambert(color, opacity = 1) {
  const m = new THREE.MeshLambertMaterial({ color });
  if (opacity < 1) {
    m.transparent = true;
    m.opacity = opacity;
    m.depthWrite = false;
  }
  return m;
}

export class View {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: false, alpha: false,
                                              preserveDrawingBuffer: false });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(COLORS.background);
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.01, 50);
    this.camera.up.set(0, 0, 1);
    this.camera.position.set(1.9, -1.7, 1.3);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.target.set(0.25, 0, 0.3);
    this.controls.addEventListener("change", () => { this.dirty = true; });
    this.controls.update();
    this.scene.add(new THREE.HemisphereLight(SKY, GROUND, HEMI_INTENSITY));
    const sun = new THREE.DirectionalLight(0xffffff, SUN_INTENSITY);
    sun.position.copy(SUN);
    this.scene.add(sun);
    this.groups = {};
    for (const name of ["obstacles", "surroundings", "fruits", "paths", "arm", "markers"]) {
      this.groups[name] = new THREE.Group();
      this.groups[name].name = name;
      this.scene.add(this.groups[name]);
    }
    this.scene.add(new THREE.AxesHelper(0.15));
    this.links = new Map();  // capsule name -> {mesh, material, radius, length}
    this.fruitMeshes = new Map();  // fruit index -> mesh
    this.renders = 0;
    this.dirty = true;
    this.resize();
    new ResizeObserver(() => this.resize()).observe(canvas.parentElement || canvas);
  }

  resize() {
    const el = this.canvas.parentElement || this.canvas;
    const w = Math.max(1, el.clientWidth);
    const h = Math.max(1, el.clientHeight);
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.dirty = true;
  }

  render() {
    this.renderer.render(this.scene, this.camera);
    this.renders += 1;
    this.dirty = false;
  }

  // Point the camera at the scene, the fruits and the arm's reach, from the front right.
  frame({ spheres, segments, boxes }, fruits) {
    const box = new THREE.Box3(new THREE.Vector3(-0.3, -0.35, -0.02), new THREE.Vector3(0.45, 0.35, 0.75));
    const grow = (c, r) => box.union(new THREE.Box3(v3(c).subScalar(r), v3(c).addScalar(r)));
    for (const s of spheres) grow(s.center, s.radius);
    for (const s of segments) { grow(s.start, s.radius); grow(s.end, s.radius); }
    for (const b of boxes) grow(b.center, Math.hypot(...b.half_extents));
    for (const f of fruits) grow(f.position, f.radius);
    const sphere = box.getBoundingSphere(new THREE.Sphere());
    const fov = (this.camera.fov * Math.PI) / 180;
    const dist = (sphere.radius / Math.sin(fov / 2)) * 0.95;
    const dir = new THREE.Vector3(0.62, -0.62, 0.48).normalize();
    this.controls.target.copy(sphere.center);
    this.camera.position.copy(sphere.center).addScaledVector(dir, dist);
    this.camera.near = dist / 100;
    this.camera.far = dist * 10;
    this.camera.updateProjectionMatrix();
    this.controls.update();
    this.dirty = true;
  }

  // -- the request's obstacles ------------------------------------------------------------------

  setObstacles({ spheres, segments, boxes }) {
    const g = this.groups.obstacles;
    dispose(g);
    if (spheres.length) {
      const mesh = new THREE.InstancedMesh(SHADED_SPHERE, shaded(COLORS.foliage, 0.35), spheres.length);
      spheres.forEach((s, i) => {
        _m.compose(v3(s.center), _q.identity(), _s.setScalar(s.radius));
        mesh.setMatrixAt(i, _m);
      });
      mesh.name = "scene.spheres";
      g.add(mesh);
    }
    if (segments.length) {
      const body = new THREE.InstancedMesh(CYLINDER, lambert(COLORS.branch), segments.length);
      const caps = new THREE.InstancedMesh(SHADED_SPHERE, shaded(COLORS.branch), 2 * segments.length);
      segments.forEach((s, i) => {
        const { mid, q, len } = along(s.start, s.end);
        _m.compose(mid, q, _s.set(s.radius, Math.max(len, 1e-9), s.radius));
        body.setMatrixAt(i, _m);
        _m.compose(v3(s.start), _q.identity(), _s.setScalar(s.radius));
        caps.setMatrixAt(2 * i, _m);
        _m.compose(v3(s.end), _q.identity(), _s.setScalar(s.radius));
        caps.setMatrixAt(2 * i + 1, _m);
      });
      body.name = "scene.segments";
      g.add(body, caps);
    }
    if (boxes.length) {
      const mesh = new THREE.InstancedMesh(BOX, lambert(COLORS.box, 0.7), boxes.length);
      boxes.forEach((b, i) => {
        const qq = b.quaternion ? new THREE.Quaternion(...b.quaternion).normalize() : _q.identity();
        _m.compose(v3(b.center), qq, _s.set(...b.half_extents));
        mesh.setMatrixAt(i, _m);
      });
      mesh.name = "scene.boxes";
      g.add(mesh);
    }
    this.dirty = true;
  }

  // -- the robot's fixed surroundings -----------------------------------------------------------

  setSurroundings(entries) {
    const g = this.groups.surroundings;
    dispose(g);
    const boxes = entries.filter((e) => e.type === "box");
    const round = entries.filter((e) => e.type === "sphere" || e.type === "capsule");
    const plane = entries.find((e) => e.type === "plane");
    if (plane) {
      const z = plane.height ?? 0;
      const floor = new THREE.Mesh(new THREE.PlaneGeometry(3, 3),
                                   new THREE.MeshBasicMaterial({ color: COLORS.plane, transparent: true,
                                                                 opacity: 0.55, depthWrite: false }));
      floor.position.set(0, 0, z - 1e-4);
      floor.name = plane.name;
      const grid = new THREE.GridHelper(3, 30, 0xa8b0b8, 0xc4cad0);
      grid.rotation.x = Math.PI / 2;
      grid.position.set(0, 0, z);
      g.add(floor, grid);
    }
    if (boxes.length) {
      const mesh = new THREE.InstancedMesh(BOX, lambert(COLORS.surroundings, 0.45), boxes.length);
      const edges = [];
      boxes.forEach((b, i) => {
        const qq = b.quaternion ? new THREE.Quaternion(...b.quaternion).normalize() : new THREE.Quaternion();
        _m.compose(v3(b.center), qq, _s.set(...b.half_extents));
        mesh.setMatrixAt(i, _m);
        const e = new THREE.LineSegments(new THREE.EdgesGeometry(BOX),
                                         new THREE.LineBasicMaterial({ color: 0x5a6068 }));
        e.matrixAutoUpdate = false;
        e.matrix.copy(_m);
        e.name = b.name;
        edges.push(e);
      });
      mesh.name = "environment.boxes";
      g.add(mesh, ...edges);
    }
    for (const e of round) {
      const a = e.type === "sphere" ? e.center : e.a;
      const b = e.type === "sphere" ? e.center : e.b;
      const { mid, q, len } = along(a, b);
      const mesh = new THREE.Mesh(new THREE.CapsuleGeometry(e.radius, len, 4, 12),
                                  lambert(COLORS.surroundings, 0.45));
      mesh.position.copy(mid);
      mesh.quaternion.copy(q);
      mesh.name = e.name;
      g.add(mesh);
    }
    this.dirty = true;
  }

  // -- fruits and lines -------------------------------------------------------------------------

  setFruits(fruits) {
    const g = this.groups.fruits;
    dispose(g);
    this.fruitMeshes.clear();
    for (const f of fruits) {
      const skipped = f.status === "skipped" || f.status === "not_reached";
      const color = skipped ? COLORS.fruitSkipped : COLORS.fruit;
      const mesh = new THREE.Mesh(SHADED_SPHERE, shaded(color));
      mesh.userData = { color, red: false };
      mesh.scale.setScalar(f.radius);
      mesh.position.copy(v3(f.position));
      mesh.name = `fruit ${f.index}`;
      g.add(mesh);
      this.fruitMeshes.set(f.index, mesh);
      const dir = f.approach ? f.approach.direction : null;
      const dist = f.approach ? f.approach.distance_m : 0;
      if (dir && dist > 0) {
        const n = Math.hypot(...dir) || 1;
        const from = f.position.map((c, k) => c - (dir[k] / n) * dist);
        const line = new THREE.Line(
          new THREE.BufferGeometry().setFromPoints([v3(from), v3(f.position)]),
          new THREE.LineDashedMaterial({ color: COLORS.approach, dashSize: 0.01, gapSize: 0.006 }));
        line.computeLineDistances();
        line.name = `approach ${f.index}`;
        g.add(line);
      }
    }
    this.dirty = true;
  }

  // Fruit `index` at `position` (held in the gripper), back on the tree (null), or hidden.
  placeFruit(index, position, visible = true) {
    const mesh = this.fruitMeshes.get(index);
    if (!mesh) return;
    if (position) mesh.position.copy(v3(position));
    mesh.visible = visible;
    this.dirty = true;
  }

  // The tool's path: one polyline, coloured by the kind of motion of each sample.
  setToolPath(points, kinds) {
    const g = this.groups.paths;
    dispose(g);
    if (points.length < 2) return;
    const geo = new THREE.BufferGeometry().setFromPoints(points.map(v3));
    const colors = new Float32Array(points.length * 3);
    const c = new THREE.Color();
    points.forEach((_, i) => {
      c.setHex(KIND_COLORS[kinds[i]] ?? KIND_COLORS.picking);
      colors.set([c.r, c.g, c.b], 3 * i);
    });
    geo.setAttribute("color", new THREE.BufferAttribute(colors, 3));
    const line = new THREE.Line(geo, new THREE.LineBasicMaterial({ vertexColors: true }));
    line.name = "tool path";
    g.add(line);
    this.dirty = true;
  }

  // -- the arm ----------------------------------------------------------------------------------

  // The capsules of one forward-kinematics state; creates the meshes on first use.
  placeArm(capsules, tool) {
    const g = this.groups.arm;
    for (const c of capsules) {
      let link = this.links.get(c.name);
      const { mid, q, len } = along(c.a, c.b);
      if (!link) {
        const material = lambert(COLORS.link);
        const mesh = new THREE.Mesh(new THREE.CapsuleGeometry(c.radius, len, 4, 14), material);
        mesh.name = c.name;
        link = { mesh, material, length: len };
        this.links.set(c.name, link);
        g.add(mesh);
      }
      link.mesh.position.copy(mid);
      link.mesh.quaternion.copy(q);
      link.mesh.scale.set(1, 1, 1);
      link.mesh.visible = true;
    }
    if (tool) {
      if (!this.toolAxes) {
        this.toolAxes = new THREE.AxesHelper(0.06);
        this.toolAxes.name = "tool frame";
        g.add(this.toolAxes);
      }
      this.toolAxes.position.copy(v3(tool.position));
      this.toolAxes.quaternion.set(...tool.quaternion);
    }
    this.dirty = true;
  }

  clearArm() {
    dispose(this.groups.arm);
    this.links.clear();
    this.toolAxes = null;
    this.dirty = true;
  }

  // Each link's colour from its clearance (m; null: unknown): red within `margin`.
  colorLinks(clearances, margin) {
    const near = new THREE.Color(COLORS.near);
    for (const [name, link] of this.links) {
      const d = clearances ? clearances[name] : null;
      if (d == null) link.material.color.setHex(COLORS.link);
      else if (d < margin) link.material.color.setHex(COLORS.within);
      else if (d < NEAR_M) {
        link.material.color.setHex(COLORS.link).lerp(near, 1 - (d - margin) / (NEAR_M - margin));
      } else link.material.color.setHex(COLORS.link);
    }
    this.dirty = true;
  }

  // The held fruit red within the margin (its clearance from /v1/check), the others plain.
  colorFruits(heldIndex, clearance, margin) {
    for (const [index, mesh] of this.fruitMeshes) {
      const red = index === heldIndex && clearance != null && clearance < margin;
      if (mesh.userData.red !== red) {
        mesh.material.color.setHex(red ? COLORS.within : mesh.userData.color);
        mesh.userData.red = red;
        this.dirty = true;
      }
    }
  }

  // The closest pair: a red dot on the link, a black one on the body, a line between.
  markClosest(closest) {
    const g = this.groups.markers;
    if (!this.marker) {
      // drawn over everything: the closest point is often inside a translucent canopy
      const over = (color) => new THREE.MeshBasicMaterial({ color, depthTest: false, transparent: true });
      const onLink = new THREE.Mesh(SPHERE, over(COLORS.closestLink));
      const onBody = new THREE.Mesh(SPHERE, over(COLORS.closestBody));
      onLink.scale.setScalar(0.009);
      onBody.scale.setScalar(0.007);
      const line = new THREE.Line(new THREE.BufferGeometry().setFromPoints([v3([0, 0, 0]), v3([0, 0, 0])]),
                                  new THREE.LineBasicMaterial({ color: COLORS.closestLink, depthTest: false, transparent: true }));
      line.frustumCulled = false;
      for (const o of [onLink, onBody, line]) o.renderOrder = 10;
      this.marker = { onLink, onBody, line };
      g.add(onLink, onBody, line);
    }
    const show = !!(closest && closest.point_on_link && closest.point_on_body);
    for (const o of Object.values(this.marker)) o.visible = show;
    if (show) {
      this.marker.onLink.position.copy(v3(closest.point_on_link));
      this.marker.onBody.position.copy(v3(closest.point_on_body));
      const pos = this.marker.line.geometry.attributes.position;
      pos.setXYZ(0, ...closest.point_on_link);
      pos.setXYZ(1, ...closest.point_on_body);
      pos.needsUpdate = true;
    }
    this.dirty = true;
  }
}
