// salt ui front-end: three.js point view of the accumulated sequence, colouring game, lasso,
// instances. The server owns the labels; the page holds one voxel-downsampled view of a frame
// window (positions, presegment id and label of a representative point per display point).
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { MODES, TOOLS, buildButtons, shortcuts } from './controls.js';

const UNLABELED_RGB = [96, 96, 96];
const NO_SEGMENT_RGB = [150, 150, 150];
const CLICK_SLOP_PX = 5;

const $ = (id) => document.getElementById(id);

const state = {
  info: null,
  classes: [],
  classById: new Map(),
  classRgb: new Uint8Array(65536 * 3),
  instanceable: new Uint8Array(65536),
  palette: new Uint8Array(0),
  paletteSize: 1,
  window: [0, 0],
  count: 0,
  positions: new Float32Array(0),
  presegment: new Uint32Array(0),
  labels: new Uint32Array(0),
  colors: new Uint8Array(0),
  hiddenFlags: new Uint8Array(0),
  hidden: new Set(),
  mode: 'mixed',
  tool: 'paint',
  currentClass: 10,
  pointSize: 2,
  mergeFirst: -1,
  busy: false,
  lasso: [],
  polygon: [],
  classCounts: new Uint32Array(65536),
};

// Hooks for the browser test and for timing figures.
const timings = { readyMs: null, viewMs: null, lastClickMs: null, lastClickServerMs: null, clicks: [] };
window.saltUi = { state, timings, ready: false, busy: () => state.busy };

// ------------------------------------------------------------------ three.js scene
const stage = $('stage');
const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
renderer.setPixelRatio(1);
renderer.setClearColor(0x10141a, 1);
stage.prepend(renderer.domElement);
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(55, 1, 0.1, 5000);
camera.up.set(0, 0, 1);
const controls = new OrbitControls(camera, renderer.domElement);
controls.enableDamping = false;
controls.screenSpacePanning = true;

const material = new THREE.ShaderMaterial({
  uniforms: { size: { value: 2.0 } },
  vertexShader: `
    attribute vec3 rgb;
    attribute float hiddenFlag;
    uniform float size;
    varying vec3 vColor;
    void main() {
      vColor = rgb;
      if (hiddenFlag > 0.5) { gl_Position = vec4(2.0, 2.0, 2.0, 1.0); gl_PointSize = 0.0; return; }
      gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0);
      gl_PointSize = size;
    }`,
  fragmentShader: `
    varying vec3 vColor;
    void main() { gl_FragColor = vec4(vColor, 1.0); }`,
});
const geometry = new THREE.BufferGeometry();
const cloud = new THREE.Points(geometry, material);
cloud.frustumCulled = false;
scene.add(cloud);

const markerGeometry = new THREE.BufferGeometry();
markerGeometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(3), 3));
const marker = new THREE.Points(markerGeometry, new THREE.PointsMaterial({ color: 0xffffff, size: 12, sizeAttenuation: false }));
marker.visible = false;
scene.add(marker);

let renderQueued = false;
function requestRender() {
  if (renderQueued) return;
  renderQueued = true;
  requestAnimationFrame(() => { renderQueued = false; renderer.render(scene, camera); });
}

// Changed points only, drawn over the last frame (kept: preserveDrawingBuffer keeps colour and
// depth; same vertices give the same depth, which LessEqual passes). A class click then costs
// O(points changed) to show, not a redraw of the whole cloud; the next full frame agrees.
const overlayScene = new THREE.Scene();
const overlayGeometry = new THREE.BufferGeometry();
const overlay = new THREE.Points(overlayGeometry, material);
overlay.frustumCulled = false;
overlayScene.add(overlay);
function drawChanged(indices) {
  if (renderQueued || indices.length > state.count / 2) { renderNow(); return; }
  const k = indices.length;
  const positions = new Float32Array(k * 3); const rgb = new Uint8Array(k * 3);
  for (let n = 0; n < k; n++) {
    const i = indices[n] * 3;
    positions[n * 3] = state.positions[i]; positions[n * 3 + 1] = state.positions[i + 1]; positions[n * 3 + 2] = state.positions[i + 2];
    rgb[n * 3] = state.colors[i]; rgb[n * 3 + 1] = state.colors[i + 1]; rgb[n * 3 + 2] = state.colors[i + 2];
  }
  overlayGeometry.dispose();
  overlayGeometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
  overlayGeometry.setAttribute('rgb', new THREE.BufferAttribute(rgb, 3, true));
  overlayGeometry.setAttribute('hiddenFlag', new THREE.BufferAttribute(new Uint8Array(k), 1));
  const autoClear = renderer.autoClear;
  renderer.autoClear = false;
  renderer.render(overlayScene, camera);
  renderer.autoClear = autoClear;
  flushGl();
}
const nextFrame = () => new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve)));

function resize() {
  const w = stage.clientWidth; const h = stage.clientHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
  const layer = $('lasso-layer');
  layer.width = w; layer.height = h;
  requestRender();
}
window.addEventListener('resize', resize);
controls.addEventListener('change', requestRender);

// ------------------------------------------------------------------ server
async function api(path, body) {
  const options = body === undefined ? {} : {
    method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body),
  };
  const response = await fetch(path, options);
  const type = response.headers.get('Content-Type') || '';
  if (!response.ok) {
    const detail = type.includes('json') ? (await response.json()).error : await response.text();
    throw new Error(detail || `${response.status} ${response.statusText}`);
  }
  return type.includes('json') ? response.json() : response;
}

function setStatus(text, kind = '') {
  const el = $('status');
  el.textContent = text;
  el.className = kind;
}

function showError(err) {
  setStatus(`⚠ ${err.message || err}`, 'error');
}

async function guarded(task) {
  if (state.busy) return undefined;
  state.busy = true;
  try { return await task(); } catch (err) { showError(err); return undefined; } finally { state.busy = false; }
}

// ------------------------------------------------------------------ colours
function mix(x) {  // integer hash, the same ids always get the same palette entry
  x ^= x >>> 16; x = Math.imul(x, 0x7feb352d); x ^= x >>> 15; x = Math.imul(x, 0x846ca68b); x ^= x >>> 16;
  return x >>> 0;
}

function setClasses(classes, palette) {
  state.classes = classes;
  state.classById = new Map(classes.map((c) => [c.id, c]));
  state.classRgb.fill(128);
  state.instanceable.fill(0);
  for (const c of classes) {
    const rgb = c.id === 0 ? UNLABELED_RGB : c.color;
    state.classRgb.set(rgb, c.id * 3);
    state.instanceable[c.id] = c.instanceable ? 1 : 0;
  }
  state.palette = Uint8Array.from(palette.flat());
  state.paletteSize = palette.length;
  if (!state.classById.has(state.currentClass)) state.currentClass = classes.find((c) => c.id !== 0)?.id ?? 0;
  renderClassList();
}

function recolor({ render = true } = {}) {
  const { count, presegment, labels, colors, hiddenFlags, classRgb, palette, paletteSize, mode, hidden } = state;
  const counts = state.classCounts; counts.fill(0);
  const hide = new Uint8Array(65536);
  for (const id of hidden) hide[id] = 1;
  for (let i = 0; i < count; i++) {
    const label = labels[i];
    const sem = label & 0xffff;
    counts[sem]++;
    hiddenFlags[i] = hide[sem];
    let r; let g; let b;
    if (mode === 'classes' || (mode === 'mixed' && sem !== 0)) {
      const k = sem * 3; r = classRgb[k]; g = classRgb[k + 1]; b = classRgb[k + 2];
    } else if (mode === 'instances') {
      const inst = label >>> 16;
      if (inst !== 0) {
        const k = (mix(inst * 65536 + sem) % paletteSize) * 3; r = palette[k]; g = palette[k + 1]; b = palette[k + 2];
      } else {
        const k = sem * 3; r = classRgb[k] * 0.45; g = classRgb[k + 1] * 0.45; b = classRgb[k + 2] * 0.45;
      }
    } else {
      const seg = presegment[i];
      if (seg === 0) { [r, g, b] = NO_SEGMENT_RGB; } else {
        const k = (mix(seg) % paletteSize) * 3; r = palette[k]; g = palette[k + 1]; b = palette[k + 2];
      }
    }
    const j = i * 3; colors[j] = r; colors[j + 1] = g; colors[j + 2] = b;
  }
  const rgbAttr = geometry.getAttribute('rgb');
  if (rgbAttr) { rgbAttr.needsUpdate = true; geometry.getAttribute('hiddenFlag').needsUpdate = true; }
  updateClassCounts();
  if (render) requestRender();
}

// ------------------------------------------------------------------ view loading
async function loadView(start, end, { fit = false } = {}) {
  const began = performance.now();
  setStatus(`loading frames ${start}–${end}…`);
  const response = await api(`/api/view?start=${start}&end=${end}`);
  const buffer = await response.arrayBuffer();
  const count = Number(response.headers.get('X-Salt-Points'));
  state.window = [start, end];
  state.count = count;
  state.positions = new Float32Array(buffer, 0, count * 3);
  state.presegment = new Uint32Array(buffer, count * 12, count);
  state.labels = new Uint32Array(buffer, count * 16, count);
  state.colors = new Uint8Array(count * 3);
  state.hiddenFlags = new Uint8Array(count);
  state.mergeFirst = -1; marker.visible = false;
  geometry.dispose();
  geometry.setAttribute('position', new THREE.BufferAttribute(state.positions, 3));
  geometry.setAttribute('rgb', new THREE.BufferAttribute(state.colors, 3, true));
  geometry.setAttribute('hiddenFlag', new THREE.BufferAttribute(state.hiddenFlags, 1));
  geometry.setDrawRange(0, count);
  recolor();
  if (fit) fitCamera();
  requestRender();
  await nextFrame();
  timings.viewMs = performance.now() - began;
  $('frame-start').value = start; $('frame-end').value = end;
  $('frame-start-out').textContent = start; $('frame-end-out').textContent = end;
  setStatus(`frames ${start}–${end}: ${count.toLocaleString()} display points`, 'ok');
  updateMetrics();
}

async function refreshLabels() {
  const [start, end] = state.window;
  const response = await api(`/api/labels?start=${start}&end=${end}`);
  const buffer = await response.arrayBuffer();
  state.labels = new Uint32Array(buffer);
  recolor();
}

// Frames the bulk of the cloud: 2nd..98th percentile of a sample, so a few far outliers do not
// shrink the scene to a dot.
function fitCamera() {
  const p = state.positions;
  if (!state.count) return;
  const step = Math.max(1, Math.floor(state.count / 50000));
  const axes = [[], [], []];
  for (let i = 0; i < state.count; i += step) for (let a = 0; a < 3; a++) axes[a].push(p[i * 3 + a]);
  const min = []; const max = [];
  for (const values of axes) {
    values.sort((x, y) => x - y);
    min.push(values[Math.floor(values.length * 0.02)]);
    max.push(values[Math.min(values.length - 1, Math.floor(values.length * 0.98))]);
  }
  const center = new THREE.Vector3((min[0] + max[0]) / 2, (min[1] + max[1]) / 2, (min[2] + max[2]) / 2);
  const radius = Math.max(5, Math.hypot(max[0] - min[0], max[1] - min[1], max[2] - min[2]) / 2);
  controls.target.copy(center);
  camera.position.set(center.x - radius * 0.55, center.y - radius * 0.75, center.z + radius * 0.75);
  camera.near = radius / 500; camera.far = radius * 40;
  camera.updateProjectionMatrix();
  controls.update();
  requestRender();
}

// ------------------------------------------------------------------ picking and lasso
function projector() {
  camera.updateMatrixWorld();
  const m = new THREE.Matrix4().multiplyMatrices(camera.projectionMatrix, camera.matrixWorldInverse).elements;
  const w = renderer.domElement.clientWidth; const h = renderer.domElement.clientHeight;
  return { m, w, h };
}

// Nearest visible display point under the cursor (within a few pixels), or -1.
function pickAt(x, y) {
  const { m, w, h } = projector();
  const p = state.positions; const hiddenFlags = state.hiddenFlags;
  const radius = Math.max(4, state.pointSize);
  let best = -1; let bestDepth = Infinity; let bestDist = Infinity;
  for (let i = 0; i < state.count; i++) {
    if (hiddenFlags[i]) continue;
    const px = p[i * 3]; const py = p[i * 3 + 1]; const pz = p[i * 3 + 2];
    const cw = m[3] * px + m[7] * py + m[11] * pz + m[15];
    if (cw <= 0) continue;
    const sx = ((m[0] * px + m[4] * py + m[8] * pz + m[12]) / cw * 0.5 + 0.5) * w;
    const dx = sx - x; if (dx > radius || dx < -radius) continue;
    const sy = (0.5 - (m[1] * px + m[5] * py + m[9] * pz + m[13]) / cw * 0.5) * h;
    const dy = sy - y; if (dy > radius || dy < -radius) continue;
    const dist = dx * dx + dy * dy;
    if (dist > radius * radius) continue;
    // Prefer the closest to the camera; among equals the closest to the cursor.
    if (cw < bestDepth - 0.05 || (Math.abs(cw - bestDepth) <= 0.05 && dist < bestDist)) { best = i; bestDepth = cw; bestDist = dist; }
  }
  return best;
}

function screenOf(i) {
  const { m, w, h } = projector();
  const p = state.positions; const px = p[i * 3]; const py = p[i * 3 + 1]; const pz = p[i * 3 + 2];
  const cw = m[3] * px + m[7] * py + m[11] * pz + m[15];
  return [((m[0] * px + m[4] * py + m[8] * pz + m[12]) / cw * 0.5 + 0.5) * w,
    (0.5 - (m[1] * px + m[5] * py + m[9] * pz + m[13]) / cw * 0.5) * h, cw];
}

// Visible display points whose projection falls inside the polygon (rasterised to a mask).
function pointsInPolygon(polygon) {
  const { m, w, h } = projector();
  const mask = document.createElement('canvas'); mask.width = w; mask.height = h;
  const ctx = mask.getContext('2d', { willReadFrequently: true });
  ctx.beginPath(); polygon.forEach(([x, y], k) => (k ? ctx.lineTo(x, y) : ctx.moveTo(x, y))); ctx.closePath();
  ctx.fillStyle = '#fff'; ctx.fill();
  const alpha = ctx.getImageData(0, 0, w, h).data;
  const p = state.positions; const inside = [];
  for (let i = 0; i < state.count; i++) {
    if (state.hiddenFlags[i]) continue;
    const px = p[i * 3]; const py = p[i * 3 + 1]; const pz = p[i * 3 + 2];
    const cw = m[3] * px + m[7] * py + m[11] * pz + m[15];
    if (cw <= 0) continue;
    const sx = Math.floor(((m[0] * px + m[4] * py + m[8] * pz + m[12]) / cw * 0.5 + 0.5) * w);
    const sy = Math.floor((0.5 - (m[1] * px + m[5] * py + m[9] * pz + m[13]) / cw * 0.5) * h);
    if (sx < 0 || sy < 0 || sx >= w || sy >= h) continue;
    if (alpha[(sy * w + sx) * 4 + 3] > 127) inside.push(i);
  }
  return inside;
}

function drawLasso() {
  const layer = $('lasso-layer'); const ctx = layer.getContext('2d');
  ctx.clearRect(0, 0, layer.width, layer.height);
  const path = state.lasso.length ? state.lasso : state.polygon;
  if (!path.length) return;
  ctx.beginPath(); path.forEach(([x, y], k) => (k ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
  if (state.lasso.length) ctx.closePath();
  ctx.strokeStyle = state.tool === 'split' ? '#c9a0ff' : '#ffffff'; ctx.lineWidth = 1.5; ctx.setLineDash([6, 4]);
  ctx.stroke();
  ctx.fillStyle = '#ffffff18'; ctx.fill();
  for (const [x, y] of state.polygon) { ctx.fillStyle = '#fff'; ctx.fillRect(x - 2, y - 2, 4, 4); }
}

function clearLasso() { state.lasso = []; state.polygon = []; drawLasso(); }

function viewBody(extra) { return { view: state.window, hidden: [...state.hidden], ...extra }; }

async function applyPolygon(polygon) {
  clearLasso();
  if (polygon.length < 3) return;
  await guarded(async () => {
    const began = performance.now();
    const inside = pointsInPolygon(polygon);
    if (!inside.length) { setStatus('no visible points inside the lasso'); return; }
    let result;
    if (state.tool === 'split') {
      result = await api('/api/split', viewBody({ points: inside }));
      setStatus(`split: ${result.changed.toLocaleString()} points got new instance ids ${result.instances.join(', ')}`, 'ok');
    } else {
      result = await api('/api/lasso', viewBody({ points: inside, class: state.currentClass }));
      setStatus(`lasso: ${result.changed.toLocaleString()} points → ${className(state.currentClass)}`, 'ok');
    }
    await refreshLabels();
    updateHistory(result);
    await nextFrame();
    timings.lastLassoMs = performance.now() - began;
  });
}

// ------------------------------------------------------------------ edits
function className(id) { return state.classById.get(id)?.name ?? `class ${id}`; }

// Draws now and waits for the GPU (a 1-pixel read), so timings cover the visible re-colour.
function flushGl() {
  const gl = renderer.getContext();
  gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
}

function renderNow() {
  renderer.render(scene, camera);
  flushGl();
}

async function paintAt(x, y) {
  await guarded(async () => {
    const began = performance.now();
    const index = pickAt(x, y);
    if (index < 0) { setStatus('no point under the cursor'); return; }
    const pickedMs = performance.now() - began;
    const classId = state.currentClass;
    const request = api('/api/assign', viewBody({ point: index, class: classId }));
    // Apply the server's rule locally at once: every display point whose representative has
    // this presegment id takes the class (instance cleared); presegment 0: the picked point only.
    const segment = state.presegment[index];
    const { labels, presegment, count } = state;
    const changed = [];
    if (segment === 0) { labels[index] = classId; changed.push(index); } else {
      for (let i = 0; i < count; i++) if (presegment[i] === segment) { labels[i] = classId; changed.push(i); }
    }
    recolor({ render: false });
    const recoloredMs = performance.now() - began;
    if (state.hidden.has(classId)) renderNow(); else drawChanged(changed);
    const shownMs = performance.now() - began;
    timings.lastClickParts = { pickMs: pickedMs, recolorMs: recoloredMs - pickedMs, drawMs: shownMs - recoloredMs };
    let result;
    try { result = await request; } catch (err) { await refreshLabels(); throw err; }
    const confirmedMs = performance.now() - began;
    timings.lastClickMs = shownMs; timings.lastClickConfirmedMs = confirmedMs;
    timings.lastClickServerMs = result.server_ms; timings.clicks.push(shownMs);
    const what = result.segment ? `segment ${result.segment}` : 'unsegmented point';
    setStatus(`${what}: ${result.points.toLocaleString()} points in all frames → ${className(classId)}`, 'ok');
    updateHistory(result);
    updateMetrics();
  });
}

async function mergeAt(x, y) {
  const index = pickAt(x, y);
  if (index < 0) { setStatus('no point under the cursor'); return; }
  const label = state.labels[index];
  if (!(label >>> 16) || !state.instanceable[label & 0xffff]) {
    setStatus('that point has no instance id (run Auto Instance, instanceable classes only)', 'error'); return;
  }
  if (state.mergeFirst < 0) {
    state.mergeFirst = index;
    markerGeometry.getAttribute('position').array.set(state.positions.subarray(index * 3, index * 3 + 3));
    markerGeometry.getAttribute('position').needsUpdate = true;
    marker.visible = true; requestRender();
    setStatus(`merge: instance ${label >>> 16} picked; click the instance to merge into it (Esc cancels)`);
    return;
  }
  const first = state.mergeFirst; state.mergeFirst = -1; marker.visible = false;
  await guarded(async () => {
    const result = await api('/api/merge', viewBody({ points: [first, index] }));
    await refreshLabels();
    setStatus(`merged instance ${result.merged} into ${result.instance} (${result.changed.toLocaleString()} points)`, 'ok');
    updateHistory(result);
  });
}

async function autoInstance() {
  await guarded(async () => {
    const minPoints = Number($('min-points').value) || 30;
    const result = await api('/api/auto_instance', { min_points: minPoints });
    await refreshLabels();
    if (state.mode === 'mixed') setMode('instances');
    setStatus(`auto instance: ${result.instances} instances (segments under ${result.min_points} points get none)`, 'ok');
    updateHistory(result);
  });
}

async function history(kind) {
  await guarded(async () => {
    const result = await api(`/api/${kind}`, {});
    await refreshLabels();
    setStatus(`${kind}: ${result.undone || result.redone}`, 'ok');
    updateHistory(result);
  });
}

async function save() {
  await guarded(async () => {
    setStatus('saving…');
    const result = await api('/api/save', {});
    setStatus(`saved ${result.files} label files to ${result.folder}/ in ${result.seconds} s`, 'ok');
    updateHistory(result);
  });
}

function updateHistory(status) {
  $('undo').disabled = !status.undo; $('redo').disabled = !status.redo;
  $('undo').title = status.undo_next ? `Undo ${status.undo_next} [Ctrl+Z]` : 'Nothing to undo';
  $('redo').title = status.redo_next ? `Redo ${status.redo_next} [Ctrl+Y]` : 'Nothing to redo';
  $('save').classList.toggle('dirty', !!status.dirty);
  $('save').textContent = status.dirty ? 'Save ●' : 'Save';
  window.saltUi.dirty = !!status.dirty;
}

function updateMetrics() {
  const parts = [`${state.count.toLocaleString()} pts shown`];
  if (state.info) parts.push(`${state.info.points.toLocaleString()} in ${state.info.frames} frames`);
  if (timings.readyMs !== null) parts.push(`opened in ${(timings.readyMs / 1000).toFixed(1)} s`);
  if (timings.lastClickMs !== null) parts.push(`last click ${timings.lastClickMs.toFixed(0)} ms`);
  $('metrics').textContent = parts.join(' · ');
}

// ------------------------------------------------------------------ class list and modes
function renderClassList() {
  const list = $('classes'); list.textContent = '';
  const filter = $('class-filter').value.trim().toLowerCase();
  let key = 1;
  state.listed = [];
  for (const c of state.classes) {
    if (filter && !c.name.toLowerCase().includes(filter) && String(c.id) !== filter) continue;
    const li = document.createElement('li');
    li.dataset.id = c.id;
    li.className = (c.id === state.currentClass ? 'current ' : '') + (state.hidden.has(c.id) ? 'hidden-class' : '');
    const shortcut = key <= 9 ? String(key++) : '';
    state.listed.push(c.id);
    const rgb = c.id === 0 ? UNLABELED_RGB : c.color;
    li.innerHTML = `<span class="key"></span><span class="swatch"></span><span class="name"></span>`
      + `<span class="inst"></span><span class="count"></span><button class="eye" title="hide/show (H); shift-click: only this (⇧H)"></button>`;
    li.querySelector('.key').textContent = shortcut;
    li.querySelector('.swatch').style.background = `rgb(${rgb.join(',')})`;
    li.querySelector('.name').textContent = `${c.name}`;
    li.querySelector('.name').title = `${c.name} (id ${c.id})${c.user ? ', user class' : ''}`;
    li.querySelector('.inst').textContent = c.instanceable ? '◆' : '';
    li.querySelector('.inst').title = c.instanceable ? 'instanceable' : '';
    li.querySelector('.eye').textContent = state.hidden.has(c.id) ? '◌' : '◉';
    li.querySelector('.eye').addEventListener('click', (event) => {
      event.stopPropagation();
      if (event.shiftKey) showOnly(c.id); else toggleHidden(c.id);
    });
    li.addEventListener('click', () => selectClass(c.id));
    list.append(li);
  }
  updateClassCounts();
}

function updateClassCounts() {
  for (const li of $('classes').children) {
    const n = state.classCounts[Number(li.dataset.id)];
    li.querySelector('.count').textContent = n ? n.toLocaleString() : '';
  }
}

function selectClass(id) {
  state.currentClass = id;
  for (const li of $('classes').children) li.classList.toggle('current', Number(li.dataset.id) === id);
  $('classes').querySelector('li.current')?.scrollIntoView({ block: 'nearest' });
  setStatus(`class: ${className(id)}${state.instanceable[id] ? ' (instanceable)' : ''}`);
}

function stepClass(delta) {
  const ids = state.classes.map((c) => c.id);
  const k = ids.indexOf(state.currentClass);
  selectClass(ids[(k + delta + ids.length) % ids.length]);
}

function toggleHidden(id) {
  if (state.hidden.has(id)) state.hidden.delete(id); else state.hidden.add(id);
  renderClassList(); recolor();
  setStatus(`${className(id)} ${state.hidden.has(id) ? 'hidden (H shows it again, U shows all)' : 'shown'}`);
}

function showOnly(id) {
  state.hidden = new Set(state.classes.map((c) => c.id).filter((k) => k !== id));
  renderClassList(); recolor();
  setStatus(`only ${className(id)} shown (U shows all)`);
}

function showAll() { state.hidden.clear(); renderClassList(); recolor(); }

function setMode(mode) {
  state.mode = mode;
  for (const b of $('modes').querySelectorAll('button')) b.classList.toggle('active', b.dataset.mode === mode);
  recolor();
}

function setTool(tool) {
  state.tool = tool;
  clearLasso(); state.mergeFirst = -1; marker.visible = false; requestRender();
  for (const b of $('tools').querySelectorAll('button')) b.classList.toggle('active', b.dataset.tool === tool);
  const drawing = tool === 'lasso' || tool === 'split';
  controls.mouseButtons.LEFT = drawing ? null : THREE.MOUSE.ROTATE;
  renderer.domElement.style.cursor = drawing ? 'crosshair' : (tool === 'paint' ? 'cell' : 'pointer');
  $('tool-hint').textContent = TOOLS.find((entry) => entry.id === tool).hint;
}

function setPointSize(size) {
  state.pointSize = Math.min(10, Math.max(1, size));
  material.uniforms.size.value = state.pointSize;
  $('point-size').value = state.pointSize; $('point-size-out').textContent = state.pointSize;
  requestRender();
}

async function setWindow(start, end) {
  const last = state.info.frames - 1;
  start = Math.max(0, Math.min(last, start)); end = Math.max(start, Math.min(last, end));
  await guarded(() => loadView(start, end));
}

// ------------------------------------------------------------------ input
let down = null;
renderer.domElement.addEventListener('pointerdown', (event) => {
  if (event.button !== 0) return;
  down = { x: event.offsetX, y: event.offsetY, moved: false };
  if (state.tool === 'lasso' || state.tool === 'split') state.lasso = [[event.offsetX, event.offsetY]];
});
renderer.domElement.addEventListener('pointermove', (event) => {
  if (!down) return;
  if (Math.hypot(event.offsetX - down.x, event.offsetY - down.y) > CLICK_SLOP_PX) down.moved = true;
  if ((state.tool === 'lasso' || state.tool === 'split') && down.moved) {
    const last = state.lasso[state.lasso.length - 1];
    if (!last || Math.hypot(event.offsetX - last[0], event.offsetY - last[1]) > 2) state.lasso.push([event.offsetX, event.offsetY]);
    drawLasso();
  }
});
renderer.domElement.addEventListener('pointerup', (event) => {
  if (!down || event.button !== 0) return;
  const { x, y, moved } = down; down = null;
  if (state.tool === 'lasso' || state.tool === 'split') {
    if (moved) { const path = state.lasso; state.lasso = []; state.polygon = []; applyPolygon(path); } else {
      state.lasso = []; state.polygon.push([x, y]); drawLasso();
    }
    return;
  }
  if (moved) return;  // a drag rotated the view
  if (state.tool === 'paint') paintAt(x, y);
  else if (state.tool === 'merge') mergeAt(x, y);
});
renderer.domElement.addEventListener('dblclick', () => {
  if (state.polygon.length >= 3) applyPolygon(state.polygon);
});
renderer.domElement.addEventListener('contextmenu', (event) => event.preventDefault());

window.addEventListener('keydown', (event) => {
  if (event.target instanceof HTMLInputElement && event.target.type !== 'range' && event.target.type !== 'checkbox') {
    if (event.key === 'Escape') event.target.blur();
    return;
  }
  const key = event.key;
  const ctrl = event.ctrlKey || event.metaKey;
  if (ctrl && (key === 'z' || key === 'Z')) { event.preventDefault(); history(event.shiftKey ? 'redo' : 'undo'); return; }
  if (ctrl && (key === 'y' || key === 'Y')) { event.preventDefault(); history('redo'); return; }
  if (ctrl && (key === 's' || key === 'S')) { event.preventDefault(); save(); return; }
  if (ctrl || event.altKey || !state.info) return;
  const last = state.info.frames - 1;
  const [start, end] = state.window;
  const actions = {
    ...shortcuts(TOOLS, setTool), ...shortcuts(MODES, setMode),
    a: () => autoInstance(), r: () => fitCamera(), u: () => showAll(),
    h: () => toggleHidden(state.currentClass), H: () => showOnly(state.currentClass),
    f: () => setWindow(0, last),
    '[': () => setWindow(start - 1, end - 1 < start - 1 ? start - 1 : end - 1),
    ']': () => (end < last ? setWindow(start + 1, end + 1) : undefined),
    '+': () => setPointSize(state.pointSize + 0.5), '=': () => setPointSize(state.pointSize + 0.5),
    '-': () => setPointSize(state.pointSize - 0.5),
    ',': () => stepClass(-1), '.': () => stepClass(1),
    Enter: () => applyPolygon(state.polygon),
    Escape: () => { clearLasso(); state.mergeFirst = -1; marker.visible = false; requestRender(); setStatus('cancelled'); },
    '?': () => $('help').classList.toggle('closed'),
  };
  let action = actions[key] || actions[key.toLowerCase()];
  if (key === 'H') action = actions.H;
  if (/^[1-9]$/.test(key) && state.listed[Number(key) - 1] !== undefined) action = () => selectClass(state.listed[Number(key) - 1]);
  if (action) { event.preventDefault(); action(); }
});

function wireControls() {
  buildButtons($('tools'), TOOLS, 'tool', setTool);
  buildButtons($('modes'), MODES, 'mode', setMode);
  $('point-size').addEventListener('input', (e) => setPointSize(Number(e.target.value)));
  const onFrames = (changed) => {
    let start = Number($('frame-start').value); let end = Number($('frame-end').value);
    if (start > end) { if (changed === 'start') end = start; else start = end; }
    $('frame-start-out').textContent = start; $('frame-end-out').textContent = end;
    return [start, end];
  };
  $('frame-start').addEventListener('input', () => onFrames('start'));
  $('frame-end').addEventListener('input', () => onFrames('end'));
  $('frame-start').addEventListener('change', () => setWindow(...onFrames('start')));
  $('frame-end').addEventListener('change', () => setWindow(...onFrames('end')));
  $('frames-all').addEventListener('click', () => setWindow(0, state.info.frames - 1));
  $('auto-instance').addEventListener('click', autoInstance);
  $('help-close').addEventListener('click', () => $('help').classList.add('closed'));
  $('undo').addEventListener('click', () => history('undo'));
  $('redo').addEventListener('click', () => history('redo'));
  $('save').addEventListener('click', save);
  $('class-filter').addEventListener('input', renderClassList);
  $('new-class-add').addEventListener('click', () => guarded(async () => {
    const hex = $('new-class-color').value;
    const result = await api('/api/classes', {
      name: $('new-class-name').value, color: hex, instanceable: $('new-class-inst').checked,
    });
    setClasses(result.classes, result.palette);
    selectClass(result.class.id);
    recolor();
    $('new-class-name').value = '';
    setStatus(`added class ${result.class.name} (id ${result.class.id})`, 'ok');
  }));
  window.addEventListener('beforeunload', (event) => { if (window.saltUi.dirty) event.preventDefault(); });
}

// ------------------------------------------------------------------ start
async function start() {
  wireControls();
  resize();
  setTool('paint');
  setMode('mixed');
  let info;
  for (;;) {
    info = await api('/api/info');
    $('load-progress').value = info.progress;
    if (info.status !== 'loading') break;
    await new Promise((resolve) => setTimeout(resolve, 150));
  }
  if (info.status === 'error') {
    $('loading').classList.add('error');
    $('loading').firstElementChild.textContent = `Loading failed: ${info.error}`;
    return;
  }
  state.info = info;
  $('run-info').textContent = `${info.sequence.split('/').slice(-4).join('/')} · ${info.frames} frames · presegments from ${info.presegment_source}/`;
  $('run-info').title = info.sequence;
  $('min-points').value = info.min_instance_points;
  for (const id of ['frame-start', 'frame-end']) $(id).max = info.frames - 1;
  const { classes, palette } = await api('/api/classes');
  setClasses(classes, palette);
  await loadView(0, info.frames - 1, { fit: true });
  $('loading').classList.add('done');
  updateHistory(info);
  selectClass(state.currentClass);
  timings.readyMs = performance.now();
  window.saltUi.ready = true;
  updateMetrics();
  setStatus(`ready: pick a class, click a segment · ${state.count.toLocaleString()} display points`, 'ok');
}

Object.assign(window.saltUi, {
  // Draw-time figures of this browser (software GL in CI): plain redraws and redraws after a colour upload.
  bench() {
    const time = (fn) => { const t = performance.now(); fn(); return +(performance.now() - t).toFixed(1); };
    const plain = [0, 1, 2].map(() => time(renderNow));
    const upload = [0, 1, 2].map(() => time(() => { geometry.getAttribute('rgb').needsUpdate = true; renderNow(); }));
    const both = [0, 1, 2].map(() => time(() => { geometry.getAttribute('rgb').needsUpdate = true; geometry.getAttribute('hiddenFlag').needsUpdate = true; renderNow(); }));
    const recolour = [0, 1, 2].map(() => time(recolor));
    geometry.setDrawRange(0, 0);
    const empty = [0, 1, 2].map(() => time(renderNow));
    geometry.setDrawRange(0, Math.floor(state.count / 4));
    const quarter = [0, 1, 2].map(() => time(renderNow));
    geometry.setDrawRange(0, state.count);
    return { plain, upload, both, recolour, empty, quarter, points: state.count };
  },
  pickAt, screenOf, pointsInPolygon, redraw: renderNow, selectClass, setMode, setTool, setWindow, fitCamera,
  // A pixel where a click picks a display point of this presegment (for the test), or null.
  findSegmentPixel(segment) {
    const w = renderer.domElement.clientWidth; const h = renderer.domElement.clientHeight;
    const candidates = [];
    for (let i = 0; i < state.count && candidates.length < 4000; i++) if (state.presegment[i] === segment && !state.hiddenFlags[i]) candidates.push(i);
    for (let k = 0; k < candidates.length; k += Math.max(1, Math.floor(candidates.length / 200))) {
      const [x, y, cw] = screenOf(candidates[k]);
      if (cw <= 0 || x < 10 || y < 10 || x > w - 10 || y > h - 40) continue;
      const hit = pickAt(Math.round(x), Math.round(y));
      if (hit >= 0 && state.presegment[hit] === segment) {
        const rect = renderer.domElement.getBoundingClientRect();
        return { x: Math.round(x), y: Math.round(y), pageX: rect.left + Math.round(x), pageY: rect.top + Math.round(y), index: hit };
      }
    }
    return null;
  },
});

start().catch(showError);
