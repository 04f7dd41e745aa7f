// markerfill view: the page. Connects to /ws of the `markerfill view` process that served it and
// draws what arrives. Message formats: clients/web/README.md (binary frames and trials, JSON text).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { deriveSticks } from './sticks.js';

// Wire marker states (protocol/README.md §3) plus 7 = coasted (file view only).
const STATE = { unset: 0, observed: 1, missing: 2, filled_live: 3, filled_smoothed: 4,
                unfillable: 5, input_rejected: 6, coasted: 7 };
const STATE_NAME = ['unset', 'observed', 'missing', 'filled (live)', 'filled (smoothed)',
                    'unfillable', 'input rejected', 'coasted'];
const FLAG = { has_sd: 1, smoothed: 2, has_predictors: 4, warming_up: 8, coasted: 16, has_states: 32 };
const PREDICTOR = [[1, 'subspace'], [2, 'relational'], [4, 'spline'], [8, 'local']];

const css = getComputedStyle(document.documentElement);
const colour = (name) => new THREE.Color(css.getPropertyValue(name).trim());
const COLOURS = {
  observed: colour('--observed'), filled: colour('--filled'), coasted: colour('--coasted'),
  rejected: colour('--rejected'), subspace: colour('--subspace'), relational: colour('--relational'),
  spline: colour('--spline'), local: colour('--local'),
};
const MARKER_RADIUS_MM = 16;  // drawn size, a little larger than real markers to be seen
const MAX_TAGS = 16;      // labels of filled markers shown at once (all labels: every drawn one)
const LIVE_HISTORY = 600;  // live frames kept for stepping back while paused
const STICK_LIVE_FRAMES = 120;  // live frames the sticks are derived from (2 s at 60 per second)
const FOLLOW_TAU_S = 0.25;      // time constant of the camera following the subject

const $ = (id) => document.getElementById(id);

// ---------------------------------------------------------------- counters for tests and users
const stats = {
  mode: null, connected: false, ws_opens: 0, messages: 0, frames: 0, meta: 0, status: 0,
  trial_frames: 0, stream: null, session_id: null, last_sequence: null, last_source_frame: null,
  markers: 0, drawn: 0, observed: 0, filled: 0, coasted: 0, rejected: 0, missing: 0,
  unfillable: 0, halos: 0, warming_up_frames: 0, coasted_frames: 0, frames_with_filled: 0,
  sessions_seen: 0, renders: 0, trail_segments: 0, filled_color: '#' + COLOURS.filled.getHexString(),
  observed_color: '#' + COLOURS.observed.getHexString(),
  run: 0, ended: false, paused: false, shown_source_frame: null, live_buffered: 0,
  sticks: 0, sticks_drawn: 0, tags: 0, warmup_models: [],
};
window.markerfillStats = stats;

// ---------------------------------------------------------------- scene
const canvas = $('scene');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
const scene = new THREE.Scene();
scene.background = new THREE.Color(css.getPropertyValue('--bg').trim());
scene.fog = new THREE.Fog(scene.background, 9000, 22000);
const camera = new THREE.PerspectiveCamera(40, 1, 10, 60000);
camera.up.set(0, 0, 1);
camera.position.set(3500, -3500, 2200);
const controls = new OrbitControls(camera, canvas);
controls.enableDamping = true;
controls.target.set(0, 0, 900);

scene.add(new THREE.HemisphereLight(0xdfe8ff, 0x202530, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 1.8);
sun.position.set(2000, -3000, 5000);
scene.add(sun);

let floor = null;
function buildFloor(upAxis, height, centre = new THREE.Vector3()) {
  if (floor) scene.remove(floor);
  floor = new THREE.Group();
  const grid = new THREE.GridHelper(8000, 16, 0x3a4658, 0x2a3442);
  grid.material.transparent = true;
  grid.material.opacity = 0.8;
  floor.add(grid);
  const disc = new THREE.Mesh(new THREE.CircleGeometry(4000, 64),
                              new THREE.MeshBasicMaterial({ color: 0x121822, depthWrite: false }));
  disc.rotation.x = -Math.PI / 2;
  disc.position.y = -1;
  floor.add(disc);
  // GridHelper lies in the XZ plane (Y up); turn it for Z-up or X-up data.
  if (upAxis === 2) floor.rotation.x = Math.PI / 2;
  if (upAxis === 0) floor.rotation.z = -Math.PI / 2;
  // Under the subject, on whole metres so the grid does not slide with every refit of the view.
  for (let a = 0; a < 3; a++) floor.position.setComponent(a, Math.round(centre.getComponent(a) / 1000) * 1000);
  floor.position.setComponent(upAxis, height);
  scene.add(floor);
}
buildFloor(2, 0);

const markerGeometry = new THREE.SphereGeometry(1, 20, 14);
const markerMaterial = new THREE.MeshStandardMaterial({ roughness: 0.35, metalness: 0.05 });
const haloMaterial = new THREE.MeshBasicMaterial({ transparent: true, opacity: 0.28, depthWrite: false, blending: THREE.AdditiveBlending });
let markers = null;  // THREE.InstancedMesh
let halos = null;
let capacity = 0;

function ensureCapacity(n) {
  if (n <= capacity && markers) return;
  for (const mesh of [markers, halos]) if (mesh) { scene.remove(mesh); mesh.dispose(); }
  capacity = Math.max(n, 1);
  markers = new THREE.InstancedMesh(markerGeometry, markerMaterial, capacity);
  halos = new THREE.InstancedMesh(markerGeometry, haloMaterial, capacity);
  for (const mesh of [markers, halos]) {
    mesh.instanceMatrix.setUsage(THREE.DynamicDrawUsage);
    mesh.frustumCulled = false;
    mesh.setColorAt(0, COLOURS.observed);
    scene.add(mesh);
  }
  halos.renderOrder = 1;
}

// Trails: where each currently filled marker was over the last TRAIL_S seconds, as long as it
// was filled (its estimated path through the gap), from the frames shown.
const TRAIL_S = 0.4;
const TRAIL_FRAMES = 48;  // history entries kept at most
const trailHistory = [];  // { positions, states } of the frames shown, oldest first
let trails = null;
let trailCapacity = 0;
const backgroundColour = new THREE.Color(css.getPropertyValue('--bg').trim());

function updateTrails() {
  if (!current) return;
  const n = current.n;
  const need = n * TRAIL_FRAMES * 2;
  if (!trails || trailCapacity < need) {
    if (trails) { scene.remove(trails); trails.geometry.dispose(); }
    trailCapacity = need;
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(3 * need), 3).setUsage(THREE.DynamicDrawUsage));
    g.setAttribute('color', new THREE.BufferAttribute(new Float32Array(3 * need), 3).setUsage(THREE.DynamicDrawUsage));
    trails = new THREE.LineSegments(g, new THREE.LineBasicMaterial({ vertexColors: true }));
    trails.frustumCulled = false;
    scene.add(trails);
  }
  const pos = trails.geometry.attributes.position.array;
  const col = trails.geometry.attributes.color.array;
  const c = new THREE.Color();
  let v = 0;
  const h = trailHistory.length;
  for (let i = 0; i < n; i++) {
    if (!current.states || !isFilled(current.states[i])) continue;
    const base = markerColour(current.states[i], current.predictors ? current.predictors[i] : 0);
    for (let k = h - 1; k > 0; k--) {
      const a = trailHistory[k], b = trailHistory[k - 1];
      if (!b.states || !isFilled(b.states[i]) || a.positions.length !== 3 * n || b.positions.length !== 3 * n) break;
      if (!Number.isFinite(a.positions[3 * i]) || !Number.isFinite(b.positions[3 * i])) break;
      for (const [frame, age] of [[a, h - 1 - k], [b, h - k]]) {
        c.copy(base).lerp(backgroundColour, Math.min(age / h, 1) * 0.85);
        pos.set(frame.positions.subarray(3 * i, 3 * i + 3), 3 * v);
        col[3 * v] = c.r; col[3 * v + 1] = c.g; col[3 * v + 2] = c.b;
        v++;
      }
    }
  }
  trails.geometry.setDrawRange(0, v);
  trails.geometry.attributes.position.needsUpdate = true;
  trails.geometry.attributes.color.needsUpdate = true;
  stats.trail_segments = v / 2;
}

// ---------------------------------------------------------------- options (legend checkboxes)
const options = { sticks: true, allLabels: false, axes: true };
for (const [id, key] of [['opt-sticks', 'sticks'], ['opt-labels', 'allLabels'], ['opt-axes', 'axes']]) {
  const box = $(id);
  box.checked = options[key];
  box.addEventListener('change', () => { options[key] = box.checked; redraw(); });
}
function setOption(key, value) {
  options[key] = value;
  $({ sticks: 'opt-sticks', allLabels: 'opt-labels', axes: 'opt-axes' }[key]).checked = value;
  redraw();
}
function redraw() {
  for (const tag of gizmoLabels) tag.hidden = !options.axes;
  if (current) { updateSticks(); updateTags(); }
}

// ---------------------------------------------------------------- sticks
// Derived in the page (sticks.js), not in `markerfill view`: the file view has the whole trial
// here anyway, and live the page sees enough frames; one implementation serves both modes
// and the wire format stays as it is.
let sticks = [];  // [[i, j], …] marker index pairs
let stickLines = null;
let stickCapacity = 0;
const stickColour = new THREE.Color(0x8fa3bf);
let visibleMarkers = new Uint8Array(0);  // of the frame shown: drawn (1) or not (0)

function setSticks(pairs) {
  sticks = pairs;
  stats.sticks = pairs.length;
  redraw();
}

function updateSticks() {
  if (!current) return;
  if (!stickLines || stickCapacity < 2 * sticks.length) {
    if (stickLines) { scene.remove(stickLines); stickLines.geometry.dispose(); }
    stickCapacity = Math.max(2 * sticks.length, 2);
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(3 * stickCapacity), 3).setUsage(THREE.DynamicDrawUsage));
    stickLines = new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color: stickColour, transparent: true, opacity: 0.7 }));
    stickLines.frustumCulled = false;
    scene.add(stickLines);
  }
  const pos = stickLines.geometry.attributes.position.array;
  const p = current.positions;
  let v = 0;
  if (options.sticks) {
    for (const [i, j] of sticks) {
      if (i >= current.n || j >= current.n || !visibleMarkers[i] || !visibleMarkers[j]) continue;
      pos.set(p.subarray(3 * i, 3 * i + 3), 3 * v);
      pos.set(p.subarray(3 * j, 3 * j + 3), 3 * v + 3);
      v += 2;
    }
  }
  stickLines.visible = options.sticks;
  stickLines.geometry.setDrawRange(0, v);
  stickLines.geometry.attributes.position.needsUpdate = true;
  stats.sticks_drawn = v / 2;
}

// Live: the first STICK_LIVE_FRAMES frames of each run with markers observed, then once.
let stickKey = '';
let stickSamples = [];
function collectLiveSticks(f) {
  const key = `${stats.stream}|${stats.session_id}|${stats.run}|${labelKey}`;
  if (key !== stickKey) {
    // The same marker set keeps its sticks until the new run's are derived.
    const sameMarkers = stickKey.split('|').slice(3).join('|') === labelKey;
    stickKey = key;
    stickSamples = [];
    if (!sameMarkers) setSticks([]);
  }
  if (!stickSamples || stickSamples.length >= STICK_LIVE_FRAMES) return;
  let observed = 0;
  for (let i = 0; i < f.n; i++) observed += f.states[i] === STATE.observed;
  if (observed < 2) return;
  if (stickSamples.length && stickSamples[0].n !== f.n) stickSamples = [];
  stickSamples.push(f);
  if (stickSamples.length === STICK_LIVE_FRAMES) deriveLiveSticks();
}
function deriveLiveSticks() {
  if (!stickSamples || stickSamples.length < 10) return;
  const n = stickSamples[0].n, frames = stickSamples.length;
  const positions = new Float32Array(3 * n * frames), states = new Uint8Array(n * frames);
  stickSamples.forEach((f, t) => { positions.set(f.positions, 3 * n * t); states.set(f.states, n * t); });
  stickSamples = null;  // once per run
  setSticks(deriveSticks(positions, n, frames, states));
}

// ---------------------------------------------------------------- axes gizmo
// A corner view of the x / y / z axes turned like the scene, so the data's up axis points up.
const GIZMO_PX = 96;
const GIZMO_MARGIN_PX = 14;
const gizmoScene = new THREE.Scene();
const gizmoCamera = new THREE.OrthographicCamera(-1.5, 1.5, 1.5, -1.5, 0.1, 10);
const AXIS_COLOURS = [0xff5a5f, 0x4cd97b, 0x4f8dff];
{
  const shaft = new THREE.CylinderGeometry(0.045, 0.045, 1, 10).translate(0, 0.5, 0);
  const head = new THREE.ConeGeometry(0.12, 0.3, 14).translate(0, 1.05, 0);
  for (let a = 0; a < 3; a++) {
    const material = new THREE.MeshBasicMaterial({ color: AXIS_COLOURS[a] });
    const axis = new THREE.Group();
    axis.add(new THREE.Mesh(shaft, material), new THREE.Mesh(head, material));
    if (a === 0) axis.rotation.z = -Math.PI / 2;  // +Y → +X
    if (a === 2) axis.rotation.x = Math.PI / 2;   // +Y → +Z
    gizmoScene.add(axis);
  }
}
const gizmoLabels = ['x', 'y', 'z'].map((name, a) => {
  const tag = document.createElement('div');
  tag.className = 'gizmo-label';
  tag.id = `gizmo-${name}`;
  tag.textContent = name.toUpperCase();
  tag.style.color = `#${AXIS_COLOURS[a].toString(16).padStart(6, '0')}`;
  document.body.appendChild(tag);
  return tag;
});

// Page pixel position of a point of the gizmo scene.
function gizmoPixel(point) {
  const v = point.clone().project(gizmoCamera);
  const left = window.innerWidth - GIZMO_MARGIN_PX - GIZMO_PX, top = window.innerHeight - GIZMO_MARGIN_PX - GIZMO_PX;
  return { x: left + (v.x * 0.5 + 0.5) * GIZMO_PX, y: top + (-v.y * 0.5 + 0.5) * GIZMO_PX };
}

function renderGizmo() {
  if (!options.axes) return;
  const direction = camera.position.clone().sub(controls.target).normalize();
  gizmoCamera.position.copy(direction).multiplyScalar(4);
  gizmoCamera.up.copy(camera.up);
  gizmoCamera.lookAt(0, 0, 0);
  gizmoCamera.updateMatrixWorld();
  const size = new THREE.Vector2();
  renderer.getSize(size);
  renderer.autoClear = false;
  renderer.clearDepth();
  renderer.setScissorTest(true);
  renderer.setScissor(size.x - GIZMO_MARGIN_PX - GIZMO_PX, GIZMO_MARGIN_PX, GIZMO_PX, GIZMO_PX);
  renderer.setViewport(size.x - GIZMO_MARGIN_PX - GIZMO_PX, GIZMO_MARGIN_PX, GIZMO_PX, GIZMO_PX);
  renderer.render(gizmoScene, gizmoCamera);
  renderer.setScissorTest(false);
  renderer.setViewport(0, 0, size.x, size.y);
  renderer.autoClear = true;
  for (let a = 0; a < 3; a++) {
    const at = gizmoPixel(new THREE.Vector3().setComponent(a, 1.42));
    gizmoLabels[a].style.left = `${at.x}px`;
    gizmoLabels[a].style.top = `${at.y}px`;
  }
}

function resize() {
  const w = window.innerWidth, h = window.innerHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();

// ---------------------------------------------------------------- the frame being shown
let labels = [];
let labelKey = '';
let current = null;  // { n, positions, states, sd, predictors, flags }
let upAxis = 2;
let fitted = false;
const followTarget = new THREE.Vector3();

function markerColour(state, predictor) {
  if (state === STATE.observed) return COLOURS.observed;
  if (state === STATE.input_rejected) return COLOURS.rejected;
  if (state === STATE.coasted) return COLOURS.coasted;
  if (predictor) {  // the strongest contributor, in the legend's order
    for (const [bit, name] of PREDICTOR) if (predictor & bit) return COLOURS[name];
  }
  return COLOURS.filled;
}

function isFilled(state) {
  return state === STATE.filled_live || state === STATE.filled_smoothed || state === STATE.coasted;
}

// Vertical axis: over a frame of a person the vertical extent is the largest.
function chooseUpAxis(pos, n) {
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  let count = 0;
  for (let i = 0; i < n; i++) {
    const x = pos[3 * i], y = pos[3 * i + 1], z = pos[3 * i + 2];
    if (!Number.isFinite(x) || !Number.isFinite(y) || !Number.isFinite(z)) continue;
    count++;
    for (let a = 0; a < 3; a++) { lo[a] = Math.min(lo[a], pos[3 * i + a]); hi[a] = Math.max(hi[a], pos[3 * i + a]); }
  }
  if (count < 3) return null;
  const ext = [0, 1, 2].map((a) => hi[a] - lo[a]);
  const axis = ext.indexOf(Math.max(...ext));
  return { axis, lo, hi };
}

function fitCamera(pos, n) {
  const box = chooseUpAxis(pos, n);
  if (!box) return;
  upAxis = box.axis;
  const up = new THREE.Vector3().setComponent(upAxis, 1);
  camera.up.copy(up);
  const centre = new THREE.Vector3((box.lo[0] + box.hi[0]) / 2, (box.lo[1] + box.hi[1]) / 2,
                                   (box.lo[2] + box.hi[2]) / 2);
  const size = Math.max(...[0, 1, 2].map((a) => box.hi[a] - box.lo[a]), 500);
  const floorHeight = box.lo[upAxis] > -300 && box.lo[upAxis] < 400 ? 0 : box.lo[upAxis];
  buildFloor(upAxis, floorHeight, centre);
  // A three-quarter view from the front-right, slightly above.
  const h1 = (upAxis + 1) % 3, h2 = (upAxis + 2) % 3;
  const offset = new THREE.Vector3();
  offset.setComponent(h1, 1.05 * size);
  offset.setComponent(h2, -1.3 * size);
  offset.setComponent(upAxis, 0.45 * size);
  controls.target.copy(centre);
  followTarget.copy(centre);
  camera.position.copy(centre).add(offset);
  controls.update();
  fitted = true;
}

const tmpMatrix = new THREE.Matrix4();
const tmpColour = new THREE.Color();
const zeroMatrix = new THREE.Matrix4().makeScale(0, 0, 0);

function show(frame) {
  const { n, positions, states, sd, predictors, flags } = frame;
  ensureCapacity(n);
  current = frame;
  if (!fitted) fitCamera(positions, n);
  let drawn = 0, observed = 0, filled = 0, coasted = 0, rejected = 0, missing = 0, unfillable = 0, haloCount = 0;
  const centroid = new THREE.Vector3();
  if (visibleMarkers.length !== n) visibleMarkers = new Uint8Array(n);
  for (let i = 0; i < n; i++) {
    const x = positions[3 * i], y = positions[3 * i + 1], z = positions[3 * i + 2];
    const s = states ? states[i] : (Number.isFinite(x) ? STATE.observed : STATE.missing);
    if (s === STATE.missing) missing++;
    if (s === STATE.unfillable) unfillable++;
    const finite = Number.isFinite(x) && Number.isFinite(y) && Number.isFinite(z);
    visibleMarkers[i] = 0;
    if (!finite || s === STATE.missing || s === STATE.unfillable) {
      markers.setMatrixAt(i, zeroMatrix);
      halos.setMatrixAt(i, zeroMatrix);
      continue;
    }
    drawn++;
    visibleMarkers[i] = 1;
    centroid.x += x; centroid.y += y; centroid.z += z;
    if (s === STATE.observed) observed++;
    else if (s === STATE.input_rejected) rejected++;
    else if (s === STATE.coasted) { coasted++; filled++; }
    else if (isFilled(s)) filled++;
    const c = markerColour(s, predictors ? predictors[i] : 0);
    const r = s === STATE.observed ? MARKER_RADIUS_MM : MARKER_RADIUS_MM * 1.3;
    tmpMatrix.makeScale(r, r, r).setPosition(x, y, z);
    markers.setMatrixAt(i, tmpMatrix);
    markers.setColorAt(i, c);
    const sigma = sd ? sd[i] : NaN;
    if (s !== STATE.observed && Number.isFinite(sigma) && sigma > 0) {
      // The halo's surface lies 1σ beyond the marker's.
      const hr = r + sigma;
      tmpMatrix.makeScale(hr, hr, hr).setPosition(x, y, z);
      halos.setMatrixAt(i, tmpMatrix);
      halos.setColorAt(i, tmpColour.copy(c));
      haloCount++;
    } else {
      halos.setMatrixAt(i, zeroMatrix);
    }
  }
  for (let i = n; i < capacity; i++) { markers.setMatrixAt(i, zeroMatrix); halos.setMatrixAt(i, zeroMatrix); }
  for (const mesh of [markers, halos]) {
    mesh.count = capacity;
    mesh.instanceMatrix.needsUpdate = true;
    if (mesh.instanceColor) mesh.instanceColor.needsUpdate = true;
    mesh.boundingSphere = null;
  }
  if (drawn > 0) {
    centroid.divideScalar(drawn);
    followTarget.copy(centroid);
  }
  Object.assign(stats, { markers: n, drawn, observed, filled, coasted, rejected, missing, unfillable, halos: haloCount });
  if (filled > 0) stats.frames_with_filled++;
  if (flags & FLAG.warming_up) stats.warming_up_frames++;
  if (flags & FLAG.coasted) stats.coasted_frames++;
  $('badge-warmup').hidden = !(flags & FLAG.warming_up);
  $('badge-coasted').hidden = !(flags & FLAG.coasted);
  $('legend-predictors').hidden = !predictors;
  updateTrails();
  updateSticks();
  $('st-markers').textContent = `${observed} observed · ${filled} filled` + (missing + unfillable ? ` · ${missing + unfillable} none` : '');
  updateTags();
}

// Labels next to the filled markers, or next to every drawn one with the "all labels" option
// (hover shows any marker's).
const tagPool = [];
function updateTags() {
  const host = $('labels');
  let used = 0;
  if (current) {
    const { n, positions, states } = current;
    const v = new THREE.Vector3();
    const limit = options.allLabels ? n : MAX_TAGS;
    for (let i = 0; i < n && used < limit; i++) {
      const s = states ? states[i] : STATE.observed;
      const wanted = options.allLabels ? visibleMarkers[i] === 1 : isFilled(s);
      if (!wanted || !Number.isFinite(positions[3 * i])) continue;
      v.set(positions[3 * i], positions[3 * i + 1], positions[3 * i + 2]).project(camera);
      if (v.z > 1) continue;
      let tag = tagPool[used];
      if (!tag) { tag = document.createElement('div'); host.appendChild(tag); tagPool.push(tag); }
      tag.className = isFilled(s) ? 'tag' : 'tag plain';
      tag.hidden = false;
      tag.textContent = labels[i] || `M${i + 1}`;
      tag.style.left = `${(v.x * 0.5 + 0.5) * window.innerWidth}px`;
      tag.style.top = `${(-v.y * 0.5 + 0.5) * window.innerHeight}px`;
      used++;
    }
  }
  for (let i = used; i < tagPool.length; i++) tagPool[i].hidden = true;
  stats.tags = used;
}

// ---------------------------------------------------------------- hover
const raycaster = new THREE.Raycaster();
const pointer = new THREE.Vector2();
let pointerEvent = null;
canvas.addEventListener('pointermove', (e) => { pointerEvent = e; updateHover(); });
canvas.addEventListener('pointerleave', () => { pointerEvent = null; $('tooltip').hidden = true; });

function updateHover() {
  const tip = $('tooltip');
  if (!pointerEvent || !markers || !current) { tip.hidden = true; return; }
  pointer.set((pointerEvent.clientX / window.innerWidth) * 2 - 1, -(pointerEvent.clientY / window.innerHeight) * 2 + 1);
  raycaster.setFromCamera(pointer, camera);
  const hit = raycaster.intersectObject(markers, false)[0];
  if (!hit || hit.instanceId >= current.n) { tip.hidden = true; return; }
  const i = hit.instanceId;
  const info = describe(i);
  let html = `<b>${escapeHtml(info.label)}</b><br>${info.state_name}`;
  if (info.predictors.length) html += ` · ${info.predictors.join(' + ')}`;
  if (Number.isFinite(info.sd_mm)) html += `<br>1σ ${info.sd_mm.toFixed(1)} mm`;
  html += `<br><span class="dim">${info.position_mm.map((c) => c.toFixed(0)).join(', ')} mm</span>`;
  tip.innerHTML = html;
  tip.style.left = `${pointerEvent.clientX + 14}px`;
  tip.style.top = `${pointerEvent.clientY + 10}px`;
  tip.hidden = false;
}

function escapeHtml(s) {
  return s.replace(/[&<>"]/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;' }[c]));
}

// What the page shows for marker i of the current frame (used by the tooltip and by tests).
function describe(i) {
  const f = current;
  if (!f || i < 0 || i >= f.n) return null;
  const state = f.states ? f.states[i] : (Number.isFinite(f.positions[3 * i]) ? STATE.observed : STATE.missing);
  const m = new THREE.Matrix4();
  markers.getMatrixAt(i, m);
  const visible = m.elements[0] !== 0;
  const c = new THREE.Color();
  if (markers.instanceColor) markers.getColorAt(i, c);
  const h = new THREE.Matrix4();
  halos.getMatrixAt(i, h);
  const p = f.predictors ? f.predictors[i] : 0;
  return {
    label: labels[i] || `M${i + 1}`, state, state_name: STATE_NAME[state] || String(state),
    visible, color: '#' + c.getHexString(), radius_mm: m.elements[0], halo_radius_mm: h.elements[0],
    sd_mm: f.sd ? f.sd[i] : NaN, predictors: PREDICTOR.filter(([bit]) => p & bit).map(([, n]) => n),
    position_mm: [f.positions[3 * i], f.positions[3 * i + 1], f.positions[3 * i + 2]],
  };
}
window.markerfillDebug = {
  describe,
  markers: () => (current ? Array.from({ length: current.n }, (_, i) => describe(i)) : []),
  sticks: () => sticks.map(([i, j]) => [labels[i] || `M${i + 1}`, labels[j] || `M${j + 1}`]),
  setOption,
  step: (delta) => step(delta),
  togglePause: () => togglePlay(),
  // The axes gizmo: page pixels of its origin and of each axis' label, and whether it is shown.
  gizmo: () => ({
    visible: options.axes, up_axis: upAxis, origin: gizmoPixel(new THREE.Vector3()),
    axes: gizmoLabels.map((t) => ({ x: parseFloat(t.style.left), y: parseFloat(t.style.top), hidden: t.hidden })),
  }),
  camera: () => ({ target: controls.target.toArray(), follow: followTarget.toArray(), position: camera.position.toArray() }),
  centroid: () => {
    const c = [0, 0, 0];
    let k = 0;
    for (let i = 0; current && i < current.n; i++) {
      if (!visibleMarkers[i]) continue;
      for (let a = 0; a < 3; a++) c[a] += current.positions[3 * i + a];
      k++;
    }
    return k ? c.map((v) => v / k) : null;
  },
  // Page pixel coordinates of a point in mm.
  project: ([x, y, z]) => {
    const v = new THREE.Vector3(x, y, z).project(camera);
    return { x: (v.x * 0.5 + 0.5) * window.innerWidth, y: (-v.y * 0.5 + 0.5) * window.innerHeight };
  },
};

// ---------------------------------------------------------------- decoding (README.md in this folder)
function decodeFrame(buffer) {
  const dv = new DataView(buffer);
  const flags = dv.getUint8(1);
  const n = dv.getUint32(4, true);
  let off = 48;
  const positions = new Float32Array(buffer, off, 3 * n); off += 12 * n;
  const states = new Uint8Array(buffer, off, n); off += n;
  off = (off + 3) & ~3;
  let sd = null, predictors = null;
  if (flags & FLAG.has_sd) { sd = new Float32Array(buffer, off, n); off += 4 * n; }
  if (flags & FLAG.has_predictors) { predictors = new Uint8Array(buffer, off, n); off += n; }
  return {
    n, flags, positions, states, sd, predictors, run16: dv.getUint16(2, true),
    metadata_version: dv.getUint32(8, true), skipped: dv.getUint32(12, true),
    sequence: dv.getFloat64(16, true), source_frame: dv.getFloat64(24, true),
    latency_ms: dv.getFloat64(32, true), daemon_ms: dv.getFloat64(40, true),
  };
}

function decodeTrial(buffer) {
  const dv = new DataView(buffer);
  const flags = dv.getUint8(1);
  const n = dv.getUint32(4, true), frames = dv.getUint32(8, true);
  const rate = dv.getFloat32(12, true), first = dv.getFloat64(16, true);
  let off = 32;
  const positions = new Float32Array(buffer, off, 3 * n * frames); off += 12 * n * frames;
  let states = null, sd = null;
  if (flags & FLAG.has_states) { states = new Uint8Array(buffer, off, n * frames); off += n * frames; }
  off = (off + 3) & ~3;
  if (flags & FLAG.has_sd) { sd = new Float32Array(buffer, off, n * frames); }
  return { n, frames, rate, first, positions, states, sd };
}

// ---------------------------------------------------------------- live mode
let hello = null;
const metas = new Map();   // stream -> meta message
const statuses = new Map();
let viewerStatus = null;
let displayTimes = [];
// Runs of the followed stream (markerfill view numbers them: README.md in this folder): the
// newest seen per stream, and the end of stream per stream with the run it ended.
const runs = new Map();
const endsOfStream = new Map();
const liveHistory = [];  // frames received, oldest first (the newest LIVE_HISTORY)
let liveIndex = -1;      // while paused: the index in liveHistory of the frame shown
let paused = false;

function noteRun(stream, run) {
  if (!stream || !Number.isInteger(run)) return;
  if (!(runs.get(stream) >= run)) runs.set(stream, run);
  if (stream === stats.stream) stats.run = runs.get(stream);
}
const currentRun = (stream) => runs.get(stream) || 0;

// The stream ended when its newest run is the one its end of stream ended; a late frame of
// that run does not change it, the next run's first Metadata or frame does.
function updateEnded() {
  const stream = stats.stream;
  const eos = stream ? endsOfStream.get(stream) : null;
  const wasEnded = stats.ended;
  stats.ended = !!eos && eos.run >= currentRun(stream);
  $('badge-ended').hidden = !stats.ended;
  if (stats.ended && !wasEnded && stickSamples) deriveLiveSticks();
}

function setLabels(names) {
  const key = names.join('\u0000');
  if (key !== labelKey) { labels = names.slice(); labelKey = key; fitted = false; }
}

function onFrame(f) {
  stats.frames++;
  stats.last_sequence = f.sequence;
  stats.last_source_frame = f.source_frame;
  // The run modulo 2^16 on the wire: the nearest run to the newest one seen.
  const newest = currentRun(stats.stream);
  let run = newest - (newest & 0xffff) + f.run16;
  if (run < newest - 0x8000) run += 0x10000;
  f.run = run;
  noteRun(stats.stream, run);
  updateEnded();
  const meta = stats.stream ? metas.get(stats.stream) : null;
  if (meta && meta.marker_names.length === f.n) setLabels(meta.marker_names);
  else if (labels.length !== f.n) setLabels(Array.from({ length: f.n }, (_, i) => `M${i + 1}`));
  collectLiveSticks(f);
  liveHistory.push(f);
  if (liveHistory.length > LIVE_HISTORY) {
    liveHistory.shift();
    if (paused) liveIndex = Math.max(0, liveIndex - 1);
  }
  stats.live_buffered = liveHistory.length;
  const now = performance.now();
  displayTimes.push(now);
  while (displayTimes.length && displayTimes[0] < now - 2000) displayTimes.shift();
  if (paused) { updateLiveReadout(); return; }
  showLive(liveHistory.length - 1);
  $('st-e2e').textContent = Number.isFinite(f.latency_ms) ? `${f.latency_ms.toFixed(1)} ms` : '–';
}

// Shows liveHistory[k], with the trail of the frames before it.
function showLive(k) {
  const f = liveHistory[k];
  if (!f) return;
  const meta = stats.stream ? metas.get(stats.stream) : null;
  const rate = (meta && meta.rate_hz) || 100;
  trailHistory.length = 0;
  for (let j = k; j >= 0 && trailHistory.length < TRAIL_FRAMES; j--) {
    const h = liveHistory[j];
    if (h.n !== f.n || !(f.source_frame - h.source_frame <= TRAIL_S * rate) || h.source_frame > f.source_frame) break;
    trailHistory.unshift(h);
  }
  show(f);
  stats.shown_source_frame = f.source_frame;
  if (f.flags & FLAG.warming_up) {
    // What the panel said during warm-up (the browser test checks it is this run's state).
    const model = $('st-model').textContent;
    if (!stats.warmup_models.includes(model)) stats.warmup_models.push(model);
  }
  $('frame-line').textContent = `frame ${f.source_frame} · seq ${f.sequence}`;
  $('badge-topic').textContent = (f.flags & FLAG.smoothed) ? 'smoothed' : 'live';
  updateLiveReadout();
}

function updateLiveReadout() {
  if (stats.mode === 'file') return;
  const behind = paused ? liveHistory.length - 1 - liveIndex : 0;
  $('time-readout').textContent = paused ? (behind ? `paused · −${behind}` : 'paused') : 'live';
}

function fmtNs(ns) {
  if (!Number.isFinite(ns)) return '–';
  return ns >= 1e6 ? `${(ns / 1e6).toFixed(2)} ms` : `${(ns / 1e3).toFixed(0)} µs`;
}

function refreshStatus() {
  if (stats.mode === 'file') {
    $('st-rate').textContent = trial && trial.rate > 0 ? `${trial.rate} Hz` : 'unknown';
    return;
  }
  const stream = stats.stream;
  const meta = stream ? metas.get(stream) : null;
  let st = stream ? statuses.get(stream) : null;
  // A status of an earlier run or daemon session says nothing about this run.
  if (st && (st.run < currentRun(stream) || (meta && st.session_id !== meta.session_id))) st = null;
  const d = st ? st.details : null;
  const rate = (d && d.rate_hz) || (meta && meta.rate_hz);
  $('st-rate').textContent = rate ? `${Number(rate).toFixed(0)} Hz` : '–';
  const now = performance.now();
  while (displayTimes.length && displayTimes[0] < now - 2000) displayTimes.shift();
  $('st-display').textContent = `${(displayTimes.length / 2).toFixed(0)} fps`;
  const lat = d && d.latency && d.latency.live;
  $('st-p99').textContent = lat ? fmtNs(lat.p99_ns) : '–';
  // The newer of the two: Metadata announces a model first, the status then adds its rank.
  const fromStatus = d && d.model;
  const fromMeta = meta && meta.run >= currentRun(stream) ? meta.model : null;
  const model = fromStatus && !(fromMeta && fromMeta.version > fromStatus.version) ? fromStatus : fromMeta;
  if (model) {
    const rank = model.rank !== undefined ? ` · rank ${model.rank}` : '';
    $('st-model').textContent = `${model.state} v${model.version}${rank}`;
  } else {
    $('st-model').textContent = '–';
  }
  if (d) {
    const dr = d.dropped || {};
    const lost = (d.sequence && d.sequence.frames_lost) || 0;
    const total = (dr.live || 0) + (dr.smoothed || 0) + (dr.other || 0);
    $('st-losses').textContent = `${total} dropped · ${lost} lost`;
  } else {
    $('st-losses').textContent = '–';
  }
  if (viewerStatus) {
    $('st-viewer').textContent = `${viewerStatus.frames_received - viewerStatus.frames_displayed} decimated · ` +
      `${viewerStatus.frames_dropped_slow_browser} slow`;
  }
}
setInterval(refreshStatus, 250);

function onText(msg) {
  switch (msg.type) {
    case 'hello':
      hello = msg;
      stats.mode = msg.mode;
      $('timeline').hidden = false;
      document.body.classList.toggle('file-mode', msg.mode === 'file');
      document.body.classList.toggle('live-mode', msg.mode !== 'file');
      $('play').textContent = msg.mode === 'file' ? (playing ? '❚❚' : '▶') : (paused ? '▶' : '❚❚');
      updateLiveReadout();
      if (msg.mode === 'file') {
        $('source').textContent = msg.file;
        setLabels(msg.marker_names);
        $('st-rate').textContent = `${msg.rate_hz} Hz`;
      } else {
        $('source').textContent = `${msg.stream || 'any stream'} ← ${msg.endpoint}`;
        $('badge-topic').textContent = msg.topic;
      }
      break;
    case 'meta': {
      stats.meta++;
      const previous = metas.get(msg.stream);
      if (!previous || previous.session_id !== msg.session_id) stats.sessions_seen++;
      metas.set(msg.stream, msg);
      noteRun(msg.stream, msg.run);
      if (!stats.stream || (hello && !hello.stream && metas.size === 1)) stats.stream = msg.stream;
      if (msg.stream === stats.stream) {
        stats.session_id = msg.session_id;
        stats.run = currentRun(msg.stream);
        if (current && msg.marker_names.length === current.n) setLabels(msg.marker_names);
        $('source').textContent = `${msg.stream} ← ${hello ? hello.endpoint : ''}`;
      }
      updateEnded();
      refreshStatus();
      break;
    }
    case 'status':
      stats.status++;
      statuses.set(msg.stream, msg);
      refreshStatus();
      break;
    case 'eos':
      endsOfStream.set(msg.stream, msg);
      updateEnded();
      break;
    case 'viewer':
      viewerStatus = msg;
      if (msg.stream && msg.stream !== stats.stream) {
        stats.stream = msg.stream;
        stats.run = currentRun(msg.stream);
        updateEnded();
      }
      break;
  }
}

// ---------------------------------------------------------------- file mode
let trial = null;
let playing = false;
let playhead = 0;  // fractional frame index
let lastTick = 0;

function showTrialFrame(t) {
  const { n, positions, states, sd } = trial;
  const f = {
    n, flags: 0,
    positions: positions.subarray(3 * n * t, 3 * n * (t + 1)),
    states: states ? states.subarray(n * t, n * (t + 1)) : null,
    sd: sd ? sd.subarray(n * t, n * (t + 1)) : null,
    predictors: null,
    fromTrial: true,
  };
  // The trail: the trial's frames before t, at about the live display rate.
  trailHistory.length = 0;
  const span = Math.round(TRAIL_S * (trial.rate || 100));
  const step = Math.max(1, Math.ceil(span / TRAIL_FRAMES));
  for (let k = t; k >= 0 && k >= t - span; k -= step) {
    trailHistory.unshift({ positions: positions.subarray(3 * n * k, 3 * n * (k + 1)),
                           states: states ? states.subarray(n * k, n * (k + 1)) : null });
  }
  if (f.states) {
    let anyObserved = false, anyCoasted = false;
    for (let i = 0; i < n; i++) { anyObserved ||= f.states[i] === STATE.observed; anyCoasted ||= f.states[i] === STATE.coasted; }
    if (anyCoasted && !anyObserved) f.flags |= FLAG.coasted;
  }
  stats.trial_frames++;
  stats.frames++;
  show(f);
  $('slider').value = String(t);
  const time = trial.rate > 0 ? ` · ${(t / trial.rate).toFixed(2)} s` : '';
  $('time-readout').textContent = `${t + 1} / ${trial.frames}`;
  $('frame-line').textContent = `frame ${trial.first + t}${time}`;
}

function onTrial(buffer) {
  trial = decodeTrial(buffer);
  sticks = deriveSticks(trial.positions, trial.n, trial.frames, trial.states);
  stats.sticks = sticks.length;
  $('slider').max = String(Math.max(trial.frames - 1, 0));
  $('badge-topic').textContent = trial.states ? 'filled file' : 'raw file';
  playhead = 0;
  // Start on the first frame that shows a filled marker, so a filled file opens on a fill.
  if (trial.states) {
    const total = trial.n * trial.frames;
    for (let k = 0; k < total; k++) {
      if (isFilled(trial.states[k])) { playhead = Math.floor(k / trial.n); break; }
    }
  }
  showTrialFrame(playhead);
}

$('slider').addEventListener('input', (e) => { playhead = Number(e.target.value); showTrialFrame(playhead); });
$('play').addEventListener('click', () => togglePlay());
$('step-back').addEventListener('click', () => step(-1));
$('step-forward').addEventListener('click', () => step(1));
window.addEventListener('keydown', (e) => {
  if (e.ctrlKey || e.metaKey || e.altKey || e.target instanceof HTMLSelectElement) return;
  if (e.target instanceof HTMLInputElement && e.target.type !== 'range' && e.target.type !== 'checkbox') return;
  if (e.code === 'Space') { e.preventDefault(); togglePlay(); }
  else if (e.code === 'ArrowLeft' || e.code === 'ArrowRight') { e.preventDefault(); step(e.code === 'ArrowLeft' ? -1 : 1); }
  else if (e.key === 's' || e.key === 'S') setOption('sticks', !options.sticks);
  else if (e.key === 'l' || e.key === 'L') setOption('allLabels', !options.allLabels);
  else if (e.key === 'a' || e.key === 'A') setOption('axes', !options.axes);
});

// Play / pause: the trial's playback in file mode; live, whether new frames are shown (they
// are still received and kept, LIVE_HISTORY of them, to step through).
function togglePlay() {
  if (stats.mode === 'file') {
    if (!trial) return;
    playing = !playing;
    $('play').textContent = playing ? '❚❚' : '▶';
    lastTick = performance.now();
    return;
  }
  paused = !paused;
  stats.paused = paused;
  $('play').textContent = paused ? '▶' : '❚❚';
  if (paused) liveIndex = liveHistory.length - 1;
  else showLive(liveHistory.length - 1);
  updateLiveReadout();
}

// One frame back (-1) or forward (+1); pauses first.
function step(delta) {
  if (stats.mode === 'file') {
    if (!trial) return;
    if (playing) togglePlay();
    playhead = Math.min(Math.max(Math.floor(playhead) + delta, 0), trial.frames - 1);
    showTrialFrame(playhead);
    return;
  }
  if (!liveHistory.length) return;
  if (!paused) togglePlay();
  liveIndex = Math.min(Math.max(liveIndex + delta, 0), liveHistory.length - 1);
  showLive(liveIndex);
}

function tickPlayback(now) {
  if (!trial || !playing) return;
  const dt = (now - lastTick) / 1000;
  lastTick = now;
  const speed = Number($('speed').value);
  playhead += dt * (trial.rate > 0 ? trial.rate : 100) * speed;
  if (playhead >= trial.frames) playhead = 0;
  showTrialFrame(Math.floor(playhead));
}

// ---------------------------------------------------------------- socket
function connect() {
  const ws = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`);
  ws.binaryType = 'arraybuffer';
  $('conn').className = 'dot wait';
  ws.onopen = () => { stats.connected = true; stats.ws_opens++; $('conn').className = 'dot on'; };
  ws.onclose = () => {
    stats.connected = false;
    $('conn').className = 'dot';
    setTimeout(connect, 1000);
  };
  ws.onmessage = (e) => {
    stats.messages++;
    if (typeof e.data === 'string') {
      try { onText(JSON.parse(e.data)); } catch (err) { console.warn('bad text message', err); }
      return;
    }
    const kind = new DataView(e.data).getUint8(0);
    if (kind === 1) onFrame(decodeFrame(e.data));
    else if (kind === 2) onTrial(e.data);
  };
}
connect();

// ---------------------------------------------------------------- render loop
let lastRender = 0;
function animate(now) {
  requestAnimationFrame(animate);
  tickPlayback(now);
  const dt = lastRender ? Math.min((now - lastRender) / 1000, 1) : 0;
  lastRender = now;
  if (current) {
    // Follow the subject so a walking trial stays in view; by time, not per rendered frame, so
    // a slow (software) renderer follows as fast.
    const delta = followTarget.clone().sub(controls.target).multiplyScalar(1 - Math.exp(-dt / FOLLOW_TAU_S));
    controls.target.add(delta);
    camera.position.add(delta);
  }
  controls.update();
  renderer.render(scene, camera);
  renderGizmo();
  updateTags();
  updateHover();
  stats.renders++;
}
requestAnimationFrame(animate);
