// The mmgrasp viewer: the cloud and the grasps in 3-D (three.js, vendored from npm), the picture
// and the ranked table. It shows GET /v1/sample first; the form POSTs a frame to /v1/grasps.
import * as THREE from '/viewer/three.module.min.js';

const canvas = document.getElementById('view3d');
const statusEl = document.getElementById('status');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(50, 1, 0.01, 20);
let target = new THREE.Vector3(0, 0, 0.6);
let orbit = { yaw: 0, pitch: 0, dist: 0.6 };
let content = new THREE.Group();
scene.add(content);

function resize() {
  const w = canvas.clientWidth, h = canvas.clientHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}

// The camera orbits `target`; at yaw = pitch = 0 it sits where the sensor was (looking +z, y down).
function place() {
  const { yaw, pitch, dist } = orbit;
  const dir = new THREE.Vector3(Math.sin(yaw) * Math.cos(pitch), Math.sin(pitch), Math.cos(yaw) * Math.cos(pitch));
  camera.position.copy(target).addScaledVector(dir, -dist);
  camera.up.set(0, -1, 0);
  camera.lookAt(target);
  renderer.render(scene, camera);
}

let drag = null;
canvas.addEventListener('pointerdown', (e) => { drag = { x: e.clientX, y: e.clientY }; });
window.addEventListener('pointerup', () => { drag = null; });
window.addEventListener('pointermove', (e) => {
  if (!drag) return;
  orbit.yaw -= (e.clientX - drag.x) * 0.01;
  orbit.pitch = Math.max(-1.5, Math.min(1.5, orbit.pitch + (e.clientY - drag.y) * 0.01));
  drag = { x: e.clientX, y: e.clientY };
  place();
});
canvas.addEventListener('wheel', (e) => { e.preventDefault(); orbit.dist *= Math.exp(e.deltaY * 0.001); place(); }, { passive: false });
window.addEventListener('resize', () => { resize(); place(); });

// Gripper wireframe in the gripper frame (GraspNet: x approach, y closing), m: the palm 2 cm
// behind the grasp point, the fingers to the depth, a 4 cm stem.
function gripperSegments(width, depth) {
  const w = width / 2;
  return [
    [[-0.02, -w, 0], [-0.02, w, 0]],
    [[-0.02, -w, 0], [depth, -w, 0]],
    [[-0.02, w, 0], [depth, w, 0]],
    [[-0.06, 0, 0], [-0.02, 0, 0]],
  ];
}

// A GraspNet row: [score, width, height, depth, R (row-major 9), t (3), object].
function graspLines(row, colour) {
  const [, width, , depth] = row;
  const R = row.slice(4, 13), t = row.slice(13, 16);
  const apply = (p) => [0, 1, 2].map((i) => R[3 * i] * p[0] + R[3 * i + 1] * p[1] + R[3 * i + 2] * p[2] + t[i]);
  const pos = [];
  for (const [a, b] of gripperSegments(width, depth)) pos.push(...apply(a), ...apply(b));
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
  return new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color: colour }));
}

function show(answer) {
  scene.remove(content);
  content = new THREE.Group();
  const pts = answer.cloud ? answer.cloud.points : [];
  const pos = new Float32Array(pts.length * 3), col = new Float32Array(pts.length * 3);
  const centre = new THREE.Vector3();
  // Colours arrive as sRGB bytes; three.js lights and blends in linear space.
  const linear = Array.from({ length: 256 }, (_, v) => new THREE.Color().setRGB(v / 255, 0, 0, THREE.SRGBColorSpace).r);
  pts.forEach((p, i) => {
    pos.set(p, 3 * i);
    centre.add(new THREE.Vector3(p[0], p[1], p[2]));
    const c = answer.cloud.colors ? answer.cloud.colors[i] : [180, 180, 180];
    col.set([linear[c[0]], linear[c[1]], linear[c[2]]], 3 * i);
  });
  const geom = new THREE.BufferGeometry();
  geom.setAttribute('position', new THREE.BufferAttribute(pos, 3));
  geom.setAttribute('color', new THREE.BufferAttribute(col, 3));
  content.add(new THREE.Points(geom, new THREE.PointsMaterial({ size: 0.004, vertexColors: true })));
  const rows = answer.camera_grasps || [];
  rows.slice(0, 10).reverse().forEach((row, i, all) => {
    content.add(graspLines(row, i === all.length - 1 ? 0xffe600 : 0x00c8ff));
  });
  scene.add(content);
  if (pts.length) {
    centre.divideScalar(pts.length);
    target = centre;
    // A little off the sensor's viewpoint, so that depth shows.
    orbit = { yaw: 0.45, pitch: 0.3, dist: centre.length() };
  }
  if (answer.picture_png_base64) document.getElementById('picture').src = 'data:image/png;base64,' + answer.picture_png_base64;
  const body = document.getElementById('grasps');
  body.innerHTML = '';
  for (const g of answer.grasps.slice(0, 15)) {
    const tr = document.createElement('tr');
    const p = g.probability === undefined ? '-' : g.probability.toFixed(3);
    tr.innerHTML = `<td>${g.rank}</td><td>${g.score.toFixed(3)}</td><td>${p}</td><td>${g.width_m.toFixed(3)}</td>` +
      g.position_m.map((v) => `<td>${v.toFixed(3)}</td>`).join('');
    body.appendChild(tr);
  }
  resize();
  place();
  const warn = answer.warnings.length ? ' · ' + answer.warnings.join('; ') : '';
  statusEl.className = '';
  statusEl.textContent = `${answer.grasps.length} grasps from ${answer.input.points_read} points in ${answer.elapsed_ms.toFixed(0)} ms${warn}`;
  document.title = `mmgrasp viewer: ready, ${answer.grasps.length} grasps`;
}

function fail(message) {
  statusEl.className = 'error';
  statusEl.textContent = message;
  document.title = 'mmgrasp viewer: error';
}

async function answerOf(response) {
  const body = await response.json();
  if (!response.ok) throw new Error(`${response.status} ${body.error}: ${body.message}`);
  return body;
}

document.getElementById('upload').addEventListener('submit', async (e) => {
  e.preventDefault();
  const form = new FormData();
  for (const input of e.target.querySelectorAll('input')) {
    if (input.type === 'file' && input.files.length) form.append(input.name, input.files[0]);
    if (input.type === 'text' && input.value.trim()) form.append(input.name, input.value.trim());
  }
  form.append('options', JSON.stringify({ include_cloud: true, include_picture: true, drop_non_finite: true }));
  statusEl.className = '';
  statusEl.textContent = 'predicting…';
  try {
    show(await answerOf(await fetch('/v1/grasps', { method: 'POST', body: form })));
  } catch (err) {
    fail(String(err.message || err));
  }
});

resize();
fetch('/v1/sample').then(answerOf).then(show).catch((err) => fail(String(err.message || err)));
