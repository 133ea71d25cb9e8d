// ddm's live viewer: follows the session through `ddm view`'s events (the latest snapshot only),
// draws its mesh with three.js, the volume's patient planes with the labels' contours cut from
// the mesh, each label's volume over the iterations, and sends edits (EditSession) on clicks and
// buttons. Coordinates are LPS mm throughout, as on the server.
import * as THREE from 'three';
import { OrbitControls } from './OrbitControls.js';

const key = new URLSearchParams(location.search).get('key') || '';
const VIEWS = ['axial', 'coronal', 'sagittal'];
const NORMAL = { axial: 2, coronal: 1, sagittal: 0 };  // The LPS axis normal to each plane.
// The label palette of ddm's overlays (engine/volume overlay.cc), label 1 first.
const PALETTE = [[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48],
  [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212]];

const state = {
  info: null, meta: null, mesh: null, meshSeq: -1, fetching: false, snapshots: 0, meshes: 0,
  at: [0, 0, 0], slices: {}, history: [], colours: {}, lastEdit: null,
};

function api(path, options = {}) {
  const headers = Object.assign({ 'X-DDM-Key': key }, options.headers || {});
  return fetch(path, Object.assign({}, options, { headers }));
}

function colourOf(label) {
  if (state.colours[label]) return state.colours[label];
  return PALETTE[((label - 1) % PALETTE.length + PALETTE.length) % PALETTE.length];
}
const css = (rgb) => `rgb(${rgb[0]},${rgb[1]},${rgb[2]})`;

function say(text) { document.getElementById('message').textContent = text || ''; }

// ---- 3D ----------------------------------------------------------------------------------
const holder = document.getElementById('three');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio || 1);
holder.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x0b0c0e);
const camera = new THREE.PerspectiveCamera(40, 1, 0.1, 1e6);
const controls = new OrbitControls(camera, renderer.domElement);
scene.add(new THREE.AmbientLight(0xffffff, 0.45));
const light = new THREE.DirectionalLight(0xffffff, 0.9);
scene.add(light);
const material = new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide });
let surface = null;
let framed = false;

function resize() {
  const w = holder.clientWidth, h = holder.clientHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / Math.max(1, h);
  camera.updateProjectionMatrix();
  for (const v of VIEWS) drawSlice(v);
  drawPlot();
}
window.addEventListener('resize', resize);

function render() {
  light.position.copy(camera.position);
  renderer.render(scene, camera);
}
controls.addEventListener('change', render);

// The page's mesh from /api/mesh: positions, triangles and their (front, back) labels.
function parseMesh(buffer) {
  const view = new DataView(buffer);
  const magic = String.fromCharCode(...new Uint8Array(buffer, 0, 4));
  if (magic !== 'DDMM') throw new Error('not a ddm mesh');
  const nv = view.getUint32(4, true), nt = view.getUint32(8, true);
  const iteration = Number(view.getBigInt64(12, true)), revision = Number(view.getBigInt64(20, true));
  let at = 28;
  const positions = new Float32Array(buffer.slice(at, at + 12 * nv)); at += 12 * nv;
  const triangles = new Uint32Array(buffer.slice(at, at + 12 * nt)); at += 12 * nt;
  const labels = new Int32Array(buffer.slice(at, at + 8 * nt));
  return { nv, nt, iteration, revision, positions, triangles, labels };
}

function showMesh(m) {
  // One colour per triangle (its material: the higher label), so vertices are not shared.
  const pos = new Float32Array(9 * m.nt), col = new Float32Array(9 * m.nt);
  for (let t = 0; t < m.nt; ++t) {
    const rgb = colourOf(Math.max(m.labels[2 * t], m.labels[2 * t + 1]));
    for (let k = 0; k < 3; ++k) {
      const v = m.triangles[3 * t + k];
      for (let a = 0; a < 3; ++a) {
        pos[9 * t + 3 * k + a] = m.positions[3 * v + a];
        col[9 * t + 3 * k + a] = rgb[a] / 255;
      }
    }
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
  g.setAttribute('color', new THREE.BufferAttribute(col, 3));
  g.computeVertexNormals();
  if (surface) { scene.remove(surface); surface.geometry.dispose(); }
  surface = new THREE.Mesh(g, material);
  scene.add(surface);
  if (!framed && m.nt > 0) {
    g.computeBoundingSphere();
    const s = g.boundingSphere;
    const box = state.info && state.info.box;
    const centre = box ? new THREE.Vector3((box[0][0] + box[1][0]) / 2, (box[0][1] + box[1][1]) / 2,
      (box[0][2] + box[1][2]) / 2) : s.center;
    const radius = box ? 0.5 * Math.hypot(box[1][0] - box[0][0], box[1][1] - box[0][1],
      box[1][2] - box[0][2]) : s.radius;
    controls.target.copy(centre);
    // Looking from the patient's front (anterior: -y in LPS), superior (+z) up.
    camera.up.set(0, 0, 1);
    camera.position.set(centre.x, centre.y - 2.6 * radius, centre.z + 0.4 * radius);
    camera.near = radius / 100;
    camera.far = radius * 100;
    camera.updateProjectionMatrix();
    controls.update();
    framed = true;
  }
  render();
}

async function fetchMesh() {
  if (state.fetching) return;
  state.fetching = true;
  try {
    while (state.meta && state.meta.seq > state.meshSeq) {
      const seq = state.meta.seq;
      const r = await api('/api/mesh');
      const buffer = await r.arrayBuffer();
      if (buffer.byteLength >= 28) {
        state.mesh = parseMesh(buffer);
        state.meshes++;
        showMesh(state.mesh);
        for (const v of VIEWS) drawSlice(v);
      }
      state.meshSeq = seq;
    }
  } catch (e) {
    say(`mesh: ${e}`);
  } finally {
    state.fetching = false;
  }
}

// ---- Slices --------------------------------------------------------------------------------
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];

// Where sample (c, r) of slice `g` is, in the canvas: the image is fitted, aspect kept.
function fit(canvas, g) {
  const s = Math.min(canvas.width / g.width, canvas.height / g.height);
  return { s, x0: (canvas.width - s * g.width) / 2, y0: (canvas.height - s * g.height) / 2 };
}
function lpsToSample(g, p) {
  const d = [p[0] - g.origin[0], p[1] - g.origin[1], p[2] - g.origin[2]];
  return [dot(d, g.col) / g.spacing - 0.5, dot(d, g.row) / g.spacing - 0.5];
}
function sampleToLps(g, c, r) {
  return [0, 1, 2].map((a) => g.origin[a] + (c + 0.5) * g.spacing * g.col[a] +
    (r + 0.5) * g.spacing * g.row[a]);
}

async function loadSlice(view) {
  if (!state.info || !state.info.box) return;
  const at = state.at.map((x) => x.toFixed(4)).join(',');
  const r = await api(`/api/slice?view=${view}&at=${at}`);
  if (!r.ok) { say(`slice: ${await r.text()}`); return; }
  const buffer = await r.arrayBuffer();
  const n = new DataView(buffer).getUint32(0, true);
  const g = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, n)));
  const grey = new Uint8Array(buffer, 4 + n);
  const img = document.createElement('canvas');
  img.width = g.width; img.height = g.height;
  const ctx = img.getContext('2d');
  const data = ctx.createImageData(g.width, g.height);
  for (let i = 0; i < g.width * g.height; ++i) {
    data.data[4 * i] = data.data[4 * i + 1] = data.data[4 * i + 2] = grey[i];
    data.data[4 * i + 3] = 255;
  }
  ctx.putImageData(data, 0, 0);
  state.slices[view] = { grid: g, image: img };
  drawSlice(view);
}

function drawSlice(view) {
  const canvas = document.getElementById(`slice-${view}`);
  canvas.width = canvas.clientWidth; canvas.height = canvas.clientHeight;
  const ctx = canvas.getContext('2d');
  ctx.fillStyle = '#000'; ctx.fillRect(0, 0, canvas.width, canvas.height);
  const sl = state.slices[view];
  if (!sl) {
    ctx.fillStyle = '#889';
    ctx.fillText(state.info && !state.info.box ? 'no slices: ddm view … --volume FILE' : '…', 8, 16);
    return;
  }
  const g = sl.grid, f = fit(canvas, g);
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(sl.image, f.x0, f.y0, f.s * g.width, f.s * g.height);
  // The labels' contours: the mesh cut by the plane.
  const m = state.mesh, n = NORMAL[view], level = state.at[n];
  if (m) {
    ctx.lineWidth = 1.5;
    const toCanvas = (p) => {
      const [c, r] = lpsToSample(g, p);
      return [f.x0 + (c + 0.5) * f.s, f.y0 + (r + 0.5) * f.s];
    };
    const byLabel = new Map();
    for (let t = 0; t < m.nt; ++t) {
      const v = [0, 1, 2].map((k) => m.triangles[3 * t + k]);
      const p = v.map((i) => [m.positions[3 * i], m.positions[3 * i + 1], m.positions[3 * i + 2]]);
      const d = p.map((q) => q[n] - level);
      const cut = [];
      for (let k = 0; k < 3; ++k) {
        const a = k, b = (k + 1) % 3;
        if ((d[a] < 0) !== (d[b] < 0)) {
          const u = d[a] / (d[a] - d[b]);
          cut.push([0, 1, 2].map((x) => p[a][x] + u * (p[b][x] - p[a][x])));
        }
      }
      if (cut.length !== 2) continue;
      const label = Math.max(m.labels[2 * t], m.labels[2 * t + 1]);
      if (!byLabel.has(label)) byLabel.set(label, []);
      byLabel.get(label).push(cut);
    }
    for (const [label, segments] of byLabel) {
      ctx.strokeStyle = css(colourOf(label));
      ctx.beginPath();
      for (const [a, b] of segments) {
        const [x0, y0] = toCanvas(a), [x1, y1] = toCanvas(b);
        ctx.moveTo(x0, y0); ctx.lineTo(x1, y1);
      }
      ctx.stroke();
    }
  }
  // The other planes' positions.
  ctx.strokeStyle = 'rgba(255,255,255,0.25)';
  ctx.setLineDash([4, 4]);
  const [cx, cy] = (() => { const [c, r] = lpsToSample(g, state.at); return [f.x0 + (c + 0.5) * f.s, f.y0 + (r + 0.5) * f.s]; })();
  ctx.beginPath(); ctx.moveTo(cx, 0); ctx.lineTo(cx, canvas.height); ctx.moveTo(0, cy); ctx.lineTo(canvas.width, cy); ctx.stroke();
  ctx.setLineDash([]);
}

// The page coordinates of LPS point `p` on `view`'s slice (for tests and for people).
function pixelOf(view, p) {
  const canvas = document.getElementById(`slice-${view}`);
  const sl = state.slices[view];
  if (!sl) return null;
  const f = fit(canvas, sl.grid);
  const [c, r] = lpsToSample(sl.grid, p);
  const rect = canvas.getBoundingClientRect();
  const sx = rect.width / canvas.width, sy = rect.height / canvas.height;
  return { x: rect.left + (f.x0 + (c + 0.5) * f.s) * sx, y: rect.top + (f.y0 + (r + 0.5) * f.s) * sy };
}

async function edit(edits) {
  const body = JSON.stringify({ edits });
  const r = await api('/api/edit', { method: 'POST', body, headers: { 'Content-Type': 'application/json' } });
  const text = await r.text();
  if (!r.ok) {
    let message = text;
    try { message = JSON.parse(text).message; } catch (e) { /* as it is */ }
    say(message);
    return null;
  }
  say('');
  const answer = JSON.parse(text);
  state.lastEdit = answer;
  return answer;
}

function onSliceClick(view, event) {
  const canvas = event.currentTarget;
  const sl = state.slices[view];
  if (!sl) return;
  const rect = canvas.getBoundingClientRect();
  const x = (event.clientX - rect.left) * canvas.width / rect.width;
  const y = (event.clientY - rect.top) * canvas.height / rect.height;
  const f = fit(canvas, sl.grid);
  const c = (x - f.x0) / f.s - 0.5, r = (y - f.y0) / f.s - 0.5;
  if (c < -0.5 || r < -0.5 || c > sl.grid.width - 0.5 || r > sl.grid.height - 0.5) return;
  const p = sampleToLps(sl.grid, c, r);
  const mode = event.shiftKey ? 'move' : document.getElementById('mode').value;
  if (mode === 'move') {
    // The other two planes through the point.
    for (const v of VIEWS) if (v !== view) state.at[NORMAL[v]] = p[NORMAL[v]];
    syncSliders();
    for (const v of VIEWS) if (v !== view) loadSlice(v);
    drawSlice(view);
    return;
  }
  const radius = Number(document.getElementById('radius').value) || 3;
  const center = { x: p[0], y: p[1], z: p[2] };
  if (mode === 'erase') {
    edit([{ erase: { center, radius } }]);
  } else {
    const label = Math.max(1, Math.round(Number(document.getElementById('label').value) || 1));
    edit([{ addSeed: { center, radius, label } }]);
  }
}

function syncSliders() {
  const box = state.info && state.info.box;
  if (!box) return;
  for (const v of VIEWS) {
    const s = document.getElementById(`at-${v}`), a = NORMAL[v];
    s.min = box[0][a]; s.max = box[1][a]; s.value = state.at[a];
  }
}

// ---- Plot and status -----------------------------------------------------------------------
function drawPlot() {
  const canvas = document.getElementById('plot');
  canvas.width = canvas.clientWidth; canvas.height = canvas.clientHeight;
  const ctx = canvas.getContext('2d');
  ctx.fillStyle = '#0d0e10'; ctx.fillRect(0, 0, canvas.width, canvas.height);
  const h = state.history;
  if (h.length === 0) return;
  const labels = new Set();
  let vmax = 0, imin = Infinity, imax = -Infinity;
  for (const e of h) {
    imin = Math.min(imin, e.iteration); imax = Math.max(imax, e.iteration);
    for (const [l, v] of Object.entries(e.volumes)) { labels.add(l); vmax = Math.max(vmax, v); }
  }
  const L = 52, R = 8, T = 8, B = 18, w = canvas.width - L - R, hh = canvas.height - T - B;
  const X = (i) => L + (imax > imin ? (i - imin) / (imax - imin) : 0.5) * w;
  const Y = (v) => T + hh - (vmax > 0 ? v / vmax : 0) * hh;
  ctx.strokeStyle = '#445'; ctx.beginPath(); ctx.moveTo(L, T); ctx.lineTo(L, T + hh); ctx.lineTo(L + w, T + hh); ctx.stroke();
  ctx.fillStyle = '#99a'; ctx.font = '11px system-ui';
  ctx.fillText(`${vmax.toPrecision(3)} mm³`, 2, T + 10);
  ctx.fillText(`${imin}`, L, canvas.height - 4);
  ctx.fillText(`iteration ${imax}`, L + w - 80, canvas.height - 4);
  for (const l of labels) {
    ctx.strokeStyle = css(colourOf(Number(l)));
    ctx.beginPath();
    let first = true;
    for (const e of h) {
      if (!(l in e.volumes)) { first = true; continue; }
      const x = X(e.iteration), y = Y(e.volumes[l]);
      if (first) ctx.moveTo(x, y); else ctx.lineTo(x, y);
      first = false;
    }
    ctx.stroke();
  }
}

function showStatus(m) {
  document.getElementById('state').textContent = m.state + (m.stop_reason !== 'running' && m.state === 'finished' ? ` (${m.stop_reason})` : '');
  document.getElementById('progress').textContent =
    `iteration ${m.iteration} · revision ${m.revision} · ${m.vertices} vertices` +
    (m.decimated ? ` (${m.mesh_vertices} shown)` : '') +
    ` · level ${m.level + 1}/${Math.max(1, m.levels)} (h ${m.edge_length} mm)`;
  document.getElementById('rate').textContent = `${m.per_second.toFixed(1)} it/s · ${m.elapsed.toFixed(1)} s`;
  const rows = ['<tr><th>label</th><th>volume mm³</th><th>area mm²</th><th>components</th><th>χ</th></tr>'];
  for (const l of m.labels) {
    rows.push(`<tr><td><span class="swatch" style="background:${css(colourOf(l.label))}"></span>${l.label}</td>` +
      `<td>${l.volume.toFixed(1)}</td><td>${l.area.toFixed(1)}</td><td>${l.components ?? ''}</td><td>${l.euler ?? ''}</td></tr>`);
  }
  document.getElementById('labels').innerHTML = rows.join('');
  if (m.error) say(m.error);
  const rw = document.getElementById('rewind-to');
  if (!rw.dataset.touched) rw.value = Math.max(0, m.iteration - 5);
}

function onMeta(m) {
  state.meta = m;
  state.snapshots++;
  const last = state.history[state.history.length - 1];
  const volumes = {};
  for (const l of m.labels) volumes[l.label] = l.volume;
  if (!last || last.iteration !== m.iteration || last.revision !== m.revision) {
    state.history.push({ iteration: m.iteration, revision: m.revision, volumes });
    if (state.history.length > 20000) state.history.shift();
  }
  showStatus(m);
  drawPlot();
  fetchMesh();
}

// ---- Start -----------------------------------------------------------------------------------
async function start() {
  const r = await api('/api/info');
  if (!r.ok) { say(await r.text()); return; }
  state.info = await r.json();
  for (const d of state.info.labels) {
    if (d.rgb !== undefined) state.colours[d.label] = [(d.rgb >> 16) & 255, (d.rgb >> 8) & 255, d.rgb & 255];
  }
  document.getElementById('session').textContent = `${state.info.name || ''} ${state.info.session_id}`;
  document.getElementById('radius').value = (3 * (state.info.spacing || 1)).toFixed(1);
  if (state.info.box) {
    const b = state.info.box;
    state.at = [0, 1, 2].map((a) => (b[0][a] + b[1][a]) / 2);
    syncSliders();
  }
  for (const v of VIEWS) {
    document.getElementById(`slice-${v}`).addEventListener('click', (e) => onSliceClick(v, e));
    document.getElementById(`at-${v}`).addEventListener('input', (e) => {
      state.at[NORMAL[v]] = Number(e.target.value);
      loadSlice(v);
      for (const o of VIEWS) if (o !== v) drawSlice(o);
    });
  }
  document.getElementById('pause').onclick = () => edit([{ pause: {} }]);
  document.getElementById('resume').onclick = () => edit([{ resume: {} }]);
  document.getElementById('step').onclick = () => edit([{ step: { iterations: 1 } }]);
  const rw = document.getElementById('rewind-to');
  rw.addEventListener('input', () => { rw.dataset.touched = '1'; });
  document.getElementById('rewind').onclick = () => {
    rw.dataset.touched = '';
    edit([{ rewind: { iteration: String(Math.max(0, Math.round(Number(rw.value) || 0))) } }]);
  };
  const h = await api('/api/history');
  if (h.ok) state.history = await h.json();
  resize();
  await Promise.all(VIEWS.map(loadSlice));
  const events = new EventSource(`/api/events?key=${encodeURIComponent(key)}`);
  events.onmessage = (e) => onMeta(JSON.parse(e.data));
  events.onerror = () => say('lost the connection to ddm view; retrying…');
}

// For tests and the curious: the page's state, where an LPS point is on a slice, and the 3D
// view's pixel statistics.
window.ddmViewer = {
  get snapshots() { return state.snapshots; },
  get meshes() { return state.meshes; },
  get meta() { return state.meta; },
  get info() { return state.info; },
  get lastEdit() { return state.lastEdit; },
  pixelOf,
  canvasStats() {
    render();
    const gl = renderer.getContext();
    const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    const px = new Uint8Array(4 * w * h);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    let lit = 0, sum = 0, sum2 = 0;
    const n = w * h;
    for (let i = 0; i < n; ++i) {
      const y = 0.299 * px[4 * i] + 0.587 * px[4 * i + 1] + 0.114 * px[4 * i + 2];
      sum += y; sum2 += y * y;
      if (y > 40) lit++;
    }
    const mean = sum / n;
    return { width: w, height: h, mean, std: Math.sqrt(Math.max(0, sum2 / n - mean * mean)), litFraction: lit / n };
  },
};

start();
