// rtdepth page: upload or webcam → metric depth (REST /v1/depth?format=npy, WebSocket /v1/stream),
// colour-mapped depth with a colour bar and a readout under the cursor, and a three.js point cloud.
import * as THREE from 'three';
import { OrbitControls } from '/static/vendor/three/OrbitControls.js';
import { cameraText, intrinsics, parseCamera, scaledParams } from '/static/camera.js';
import { renderQuality, renderRoute } from '/static/panels.js';

const $ = (id) => document.getElementById(id);
const state = { lut: null, caps: null, models: [], last: null, file: null, cam: null, ws: null, stream: null,
                pointer: null, seq: 0 };
const MAX_POINTS = 120000;

function setState(s) { document.body.dataset.state = s; }
// the status line (#latency) says what happened last: latencies, "predicting…", or the error itself
function setStatus(text, failed = false) { const s = $('latency'); s.textContent = text; s.classList.toggle('err', failed); }
function showError(msg) {
  const e = $('error'); e.textContent = msg; e.hidden = false; setStatus(`failed: ${msg}`, true); setState('error');
}
function clearError() { $('error').hidden = true; $('error').textContent = ''; }

// ---- .npy (format 1.0/2.0, little-endian float32, C order) ----
function parseNpy(buf) {
  const bytes = new Uint8Array(buf);
  if (bytes[0] !== 0x93 || String.fromCharCode(...bytes.slice(1, 6)) !== 'NUMPY') throw new Error('not an .npy payload');
  const major = bytes[6];
  const dv = new DataView(buf);
  const hlen = major === 1 ? dv.getUint16(8, true) : dv.getUint32(8, true);
  const start = major === 1 ? 10 : 12;
  const header = new TextDecoder().decode(bytes.slice(start, start + hlen));
  if (!header.includes("'<f4'")) throw new Error('depth must be little-endian float32, got ' + header);
  const shape = header.match(/'shape':\s*\((\d+),\s*(\d+)\)/);
  const h = +shape[1], w = +shape[2];
  return { w, h, data: new Float32Array(buf, start + hlen, w * h) };
}

// ---- colour mapping: the server's tables; t = (hi - d) / (hi - lo), near = index 255 ----
function percentileRange(d) {
  const v = []; const step = Math.max(1, Math.floor(d.length / 50000));
  for (let i = 0; i < d.length; i += step) if (d[i] > 0 && isFinite(d[i])) v.push(d[i]);
  if (!v.length) return [0, 1];
  v.sort((a, b) => a - b);
  const q = (p) => v[Math.min(v.length - 1, Math.max(0, Math.round(p * (v.length - 1))))];
  return [q(0.02), q(0.98)];
}
function lut() { return state.lut[$('colormap').value] || state.lut.turbo; }
function drawDepth(depth) {
  const c = $('depth-canvas'); c.width = depth.w; c.height = depth.h;
  const ctx = c.getContext('2d'); const img = ctx.createImageData(depth.w, depth.h);
  const [lo, hi0] = depth.range; const hi = hi0 > lo ? hi0 : lo + 1e-6; const table = lut();
  for (let i = 0; i < depth.data.length; i++) {
    const d = depth.data[i]; const o = 4 * i;
    if (!(d > 0) || !isFinite(d)) { img.data[o + 3] = 255; continue; }
    const t = Math.min(1, Math.max(0, (hi - d) / (hi - lo)));
    const rgb = table[Math.round(t * 255)];
    img.data[o] = rgb[0]; img.data[o + 1] = rgb[1]; img.data[o + 2] = rgb[2]; img.data[o + 3] = 255;
  }
  ctx.putImageData(img, 0, 0);
  c.dataset.frames = String(+c.dataset.frames + 1);
  drawColorbar(lo, hi);
}
function drawColorbar(lo, hi) {
  const c = $('colorbar'); const ctx = c.getContext('2d'); const table = lut();
  for (let x = 0; x < 256; x++) { const rgb = table[x]; ctx.fillStyle = `rgb(${rgb[0]},${rgb[1]},${rgb[2]})`; ctx.fillRect(x, 0, 1, c.height); }
  // index 0 (left) is the far end (hi), 255 (right) the near end (lo)
  $('cb-far').textContent = `far ${hi.toFixed(2)} m`; $('cb-near').textContent = `${lo.toFixed(2)} m near`;
}
// the readout always belongs to the depth on screen: redrawn for every new image under a still cursor,
// back to the hint when the cursor is away (no value left over from the previous image)
function resetReadout() {
  const ro = $('readout'); delete ro.dataset.x; delete ro.dataset.y; delete ro.dataset.value;
  ro.textContent = 'move the cursor over the depth';
}
function updateReadout() {
  const d = state.last; const p = state.pointer;
  if (!d || !p) { resetReadout(); return; }
  const r = $('depth-canvas').getBoundingClientRect();
  const x = Math.min(d.w - 1, Math.max(0, Math.floor((p.x - r.left) / r.width * d.w)));
  const y = Math.min(d.h - 1, Math.max(0, Math.floor((p.y - r.top) / r.height * d.h)));
  const v = d.data[y * d.w + x];
  const ro = $('readout'); ro.dataset.x = x; ro.dataset.y = y; ro.dataset.value = v;
  ro.textContent = v > 0 ? `(${x}, ${y}): ${v.toFixed(3)} m` : `(${x}, ${y}): invalid`;
}
$('depth-canvas').addEventListener('mousemove', (ev) => { state.pointer = { x: ev.clientX, y: ev.clientY }; updateReadout(); });
$('depth-canvas').addEventListener('mouseleave', () => { state.pointer = null; resetReadout(); });
$('colormap').addEventListener('change', () => { if (state.last) drawDepth(state.last); });

// ---- point cloud (three.js) ----
const cloud = { renderer: null, scene: null, camera: null, controls: null, points: null };
function initCloud() {
  const host = $('cloud');
  try {
    cloud.renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
  } catch (err) {
    host.innerHTML = '<div class="note">WebGL is not available in this browser: no 3D view</div>'; return;
  }
  cloud.renderer.setPixelRatio(window.devicePixelRatio || 1);
  cloud.renderer.setSize(host.clientWidth, host.clientHeight);
  cloud.renderer.setClearColor(0x0b0c0f);
  host.appendChild(cloud.renderer.domElement);
  cloud.renderer.domElement.id = 'cloud-canvas';
  cloud.scene = new THREE.Scene();
  cloud.camera = new THREE.PerspectiveCamera(60, host.clientWidth / host.clientHeight, 0.01, 1000);
  cloud.controls = new OrbitControls(cloud.camera, cloud.renderer.domElement);
  cloud.controls.enableDamping = true;
  cloud.controls.addEventListener('change', renderCloud);
  new ResizeObserver(() => {
    cloud.renderer.setSize(host.clientWidth, host.clientHeight);
    cloud.camera.aspect = host.clientWidth / host.clientHeight; cloud.camera.updateProjectionMatrix(); renderCloud();
  }).observe(host);
  const tick = () => { if (cloud.controls.update()) renderCloud(); requestAnimationFrame(tick); };
  requestAnimationFrame(tick);
}
function renderCloud() { if (cloud.renderer) cloud.renderer.render(cloud.scene, cloud.camera); }
function updateCloud(depth, K, rgba, first) {
  if (!cloud.renderer) return;
  const { w, h, data } = depth; const [fx, fy, cx, cy] = K;
  const stride = Math.max(1, Math.ceil(Math.sqrt(w * h / MAX_POINTS)));
  const pos = []; const col = []; let sx = 0, sy = 0, sz = 0, n = 0;
  for (let v = 0; v < h; v += stride) for (let u = 0; u < w; u += stride) {
    const z = data[v * w + u]; if (!(z > 0) || !isFinite(z)) continue;
    const X = (u - cx) * z / fx, Y = (v - cy) * z / fy;
    pos.push(X, -Y, -z); sx += X; sy += -Y; sz += -z; n++;   // OpenCV camera → three.js (y up, looking down -z)
    const o = 4 * (v * w + u); col.push(rgba[o] / 255, rgba[o + 1] / 255, rgba[o + 2] / 255);
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
  g.setAttribute('color', new THREE.Float32BufferAttribute(col, 3));
  const scale = n ? Math.abs(sz / n) : 1;
  // world-size points that cover one pixel's footprint at the mean depth: no gaps close up, no blobs far away
  // (three.js attenuates by (H/2)/z, the viewer's focal length by (H/2)/tan(fov/2)/z: hence the tan)
  const size = 1.8 * stride * scale / fx / Math.tan(THREE.MathUtils.degToRad(cloud.camera.fov) / 2);
  const m = new THREE.PointsMaterial({ size, sizeAttenuation: true, vertexColors: true });
  if (cloud.points) { cloud.scene.remove(cloud.points); cloud.points.geometry.dispose(); cloud.points.material.dispose(); }
  cloud.points = new THREE.Points(g, m); cloud.scene.add(cloud.points);
  if (first && n) {
    cloud.controls.target.set(sx / n, sy / n, sz / n);
    cloud.camera.position.set(sx / n + 0.3 * scale, sy / n + 0.2 * scale, -0.2 * scale);  // near the camera, offset
    cloud.camera.near = scale / 100; cloud.camera.far = scale * 100; cloud.camera.updateProjectionMatrix();
    cloud.controls.update();
  }
  renderCloud();
  $('cloud').dataset.points = String(n);
  $('cloud-info').textContent = `· ${n} points (pixel stride ${stride}), fx ${fx.toFixed(1)} px`;
}

// ---- showing one result ----
function imageRGBA(source, w, h) {
  const c = $('image-canvas'); c.width = w; c.height = h;
  const ctx = c.getContext('2d', { willReadFrequently: true }); ctx.drawImage(source, 0, 0, w, h);
  return ctx.getImageData(0, 0, w, h).data;
}
function expertNames() {
  const m = state.models.find((d) => d.name === $('model').value);
  return m && Array.isArray(m.experts) ? m.experts : null;  // the service's description may name them
}
function showPanels(info) {
  const has = (v) => v !== null && v !== undefined;
  $('quality-panel').hidden = !has(info.quality) && !has(info.restored);
  if (!$('quality-panel').hidden) renderQuality($('quality'), info.quality || {}, info.restored);
  $('route-panel').hidden = !has(info.route);
  if (has(info.route)) renderRoute($('route'), info.route, expertNames());
  $('temporal-panel').hidden = !has(info.temporal);
  if (has(info.temporal)) $('temporal-state').textContent = JSON.stringify(info.temporal, null, 1);
}
function showResult(depth, source, K, info, first) {
  depth.range = percentileRange(depth.data);
  state.last = depth;
  const rgba = imageRGBA(source, depth.w, depth.h);
  drawDepth(depth);
  updateCloud(depth, K, rgba, first);
  showPanels(info);
  $('image-info').textContent = `${depth.w}×${depth.h}`;
  const parts = [`server ${info.latency_ms.toFixed(0)} ms`, `inference ${info.inference_ms.toFixed(0)} ms`];
  if (info.roundtrip_ms !== undefined) parts.push(`round trip ${info.roundtrip_ms.toFixed(0)} ms`);
  if (info.fps !== undefined) parts.push(`${info.fps.toFixed(1)} fps`);
  setStatus(parts.join(' · '));
  updateReadout();  // last: the texts above may have moved the canvas under the cursor
  setState('done');
}

// ---- the camera (field of view or focal length), checked before anything is sent ----
function camera() {
  const cam = parseCamera($('cam-kind').value, $('cam-value').value);
  const msg = $('cam-msg');
  msg.hidden = !cam.error; msg.textContent = cam.error || '';
  $('cam-value').setAttribute('aria-invalid', cam.error ? 'true' : 'false');
  return cam;
}
function cameraOrError() {
  const cam = camera();
  if (cam.error) { showError(`camera: ${cam.error} (nothing was sent)`); return null; }
  return cam;
}
function onCameraChange() {
  const cam = camera();
  if (cam.error) return;
  $('camera-info').textContent = cameraText(cam);
  if (state.stream) startWebcam(state.stream === 'file' ? state.streamFile : undefined);
  else if (state.file) predictFile(state.file);
}
$('cam-value').addEventListener('input', camera);
$('cam-value').addEventListener('change', onCameraChange);
$('cam-kind').addEventListener('change', onCameraChange);

// ---- upload (REST) ----
function query(extra, cam) {
  const p = new URLSearchParams({ model: $('model').value, ...cam.params, ...extra });
  if (state.caps && state.caps.perception.assess) p.set('assess', 'true');
  if ($('restore').checked) p.set('restore', 'true');
  return p.toString();
}
async function errorText(resp) {
  try { const j = await resp.json(); return typeof j.detail === 'string' ? j.detail : JSON.stringify(j.detail); }
  catch { return resp.statusText; }
}
async function predictFile(file) {
  if ((file.type || '').startsWith('video/')) { startWebcam(file); return; }
  stopWebcam(); clearError();
  const seq = ++state.seq; const stale = () => seq !== state.seq;  // a newer upload supersedes this one
  const cam = cameraOrError(); if (!cam) return;
  setState('busy'); setStatus('predicting…'); resetReadout();
  const form = new FormData(); form.append('file', file, file.name || 'image');
  const t0 = performance.now();
  const name = file.name || 'upload';
  let resp;
  try { resp = await fetch('/v1/depth?' + query({ format: 'npy' }, cam), { method: 'POST', body: form }); }
  catch (err) { if (!stale()) showError(`${name}: the request failed (${err.message || err})`); return; }
  if (stale()) return;
  if (!resp.ok) { showError(`${name}: ${resp.status} — ${await errorText(resp)}`); return; }
  let buf, bitmap, depth;
  try { buf = await resp.arrayBuffer(); depth = parseNpy(buf); }
  catch (err) { showError(`${name}: the response could not be read (${err.message || err})`); return; }
  const rt = performance.now() - t0;
  try { bitmap = await createImageBitmap(file); }
  catch (err) { if (!stale()) showError(`the browser cannot show ${name}: ${err.message || err}`); return; }
  if (stale() || state.stream) return;
  state.file = file; state.cam = cam;
  const K = (resp.headers.get('X-Intrinsics') || '').split(',').map(Number);
  $('camera-info').textContent = resp.headers.get('X-Intrinsics-Source') === 'assumed' ? cameraText(null) : cameraText(cam);
  const info = { latency_ms: +resp.headers.get('X-Latency-Ms'), inference_ms: +resp.headers.get('X-Inference-Ms'),
                 roundtrip_ms: rt, quality: JSON.parse(resp.headers.get('X-Quality') || 'null'),
                 route: JSON.parse(resp.headers.get('X-Route') || 'null'), temporal: null,
                 restored: resp.headers.get('X-Restored') };
  showResult(depth, bitmap, K.length === 4 && K.every(Number.isFinite) ? K : intrinsics(cam, depth.w, depth.h), info, true);
  $('downloads').hidden = false;
}
async function download(kind) {
  if (!state.file) return;
  const form = new FormData(); form.append('file', state.file, state.file.name || 'image');
  const cam = state.cam;  // the camera the shown result was computed with
  const url = kind === 'ply' ? '/v1/pointcloud?' + query({}, cam) : '/v1/depth?' + query({ format: kind }, cam);
  const resp = await fetch(url, { method: 'POST', body: form });
  if (!resp.ok) { showError(`${resp.status} — ${await errorText(resp)}`); return; }
  const a = document.createElement('a'); a.href = URL.createObjectURL(await resp.blob());
  const stem = (state.file.name || 'image').replace(/\.[^.]+$/, '');
  a.download = kind === 'ply' ? `${stem}.ply` : kind === 'npy' ? `${stem}.npy` : `${stem}_depth.png`; a.click();
}
$('dl-png16').onclick = (e) => { e.preventDefault(); download('png16'); };
$('dl-npy').onclick = (e) => { e.preventDefault(); download('npy'); };
$('dl-ply').onclick = (e) => { e.preventDefault(); download('ply'); };
$('file').addEventListener('change', (e) => { if (e.target.files.length) predictFile(e.target.files[0]); e.target.value = ''; });
const drop = $('drop');
drop.addEventListener('dragover', (e) => { e.preventDefault(); drop.classList.add('over'); });
drop.addEventListener('dragleave', () => drop.classList.remove('over'));
drop.addEventListener('keydown', (e) => { if (e.key === 'Enter' || e.key === ' ') { e.preventDefault(); $('file').click(); } });
drop.addEventListener('drop', (e) => {
  e.preventDefault(); drop.classList.remove('over');
  if (e.dataTransfer.files.length) predictFile(e.dataTransfer.files[0]);
});

// ---- webcam or a video file (WebSocket /v1/stream, one frame in flight, temporal filter per stream) ----
function stopWebcam() {
  if (state.ws) { state.ws.close(); state.ws = null; }
  const video = $('video');
  if (state.stream && state.stream !== 'file') state.stream.getTracks().forEach((t) => t.stop());
  if (state.stream === 'file') { video.pause(); URL.revokeObjectURL(video.src); video.removeAttribute('src'); }
  state.stream = null; state.streamFile = null;
  $('webcam').textContent = 'start webcam'; video.hidden = true;
}
async function startWebcam(file) {
  stopWebcam(); clearError(); state.seq++;  // an upload still in flight is not shown over the stream
  const cam = cameraOrError(); if (!cam) return;
  const video = $('video');
  if (file) {  // a video file plays in a loop and is streamed like the webcam
    video.srcObject = null; video.src = URL.createObjectURL(file); video.loop = true; state.stream = 'file'; state.streamFile = file;
    try { await video.play(); } catch (err) { stopWebcam(); showError(`${file.name}: the browser cannot play this video (${err.message})`); return; }
    $('webcam').textContent = 'stop video';
  } else {
    let media;
    try { media = await navigator.mediaDevices.getUserMedia({ video: { width: 640, height: 480 } }); }
    catch (err) { showError(`webcam: ${err.name}: ${err.message}`); return; }
    state.stream = media; video.srcObject = media; await video.play();
    $('webcam').textContent = 'stop webcam';
  }
  setState('busy'); setStatus('streaming…'); resetReadout();
  const proto = location.protocol === 'https:' ? 'wss' : 'ws';
  // frames go out at most 640 px wide: a focal length in pixels of the source scales with them
  const frameW = (vw) => Math.min(640, vw || 640);
  const scale = frameW(video.videoWidth) / (video.videoWidth || 640);
  const params = new URLSearchParams({ model: $('model').value, temporal: $('temporal').value, output: 'npy',
                                       ...scaledParams(cam, scale) });
  $('camera-info').textContent = cameraText(cam, scale);
  if (state.caps && state.caps.perception.assess) params.set('assess', 'true');
  if ($('restore').checked) params.set('restore', 'true');
  const ws = new WebSocket(`${proto}://${location.host}/v1/stream?${params}`); ws.binaryType = 'arraybuffer';
  state.ws = ws;
  const grab = document.createElement('canvas'); let pending = null; let sent = 0; let first = true;
  let inflight = false; let refused = false; const times = [];
  const sendFrame = () => {
    if (inflight || ws.readyState !== WebSocket.OPEN || !state.stream) return;
    inflight = true;
    const w = frameW(video.videoWidth); const h = Math.round(w * (video.videoHeight || 480) / (video.videoWidth || 640));
    grab.width = w; grab.height = h; grab.getContext('2d').drawImage(video, 0, 0, w, h);
    sent = performance.now();
    grab.toBlob((b) => { if (b && ws.readyState === WebSocket.OPEN) ws.send(b); }, 'image/jpeg', 0.85);
  };
  ws.onmessage = async (ev) => {
    if (typeof ev.data === 'string') {
      const msg = JSON.parse(ev.data);
      if (msg.type === 'ready') sendFrame();
      else if (msg.type === 'error') {
        if (msg.frame === undefined) refused = true;  // settings refused: the close that follows adds nothing
        showError(`stream: ${msg.message}`);
        if (msg.frame !== undefined) { inflight = false; sendFrame(); }
      } else if (msg.type === 'depth') { pending = msg; if (!msg.bytes) { inflight = false; sendFrame(); } }
      return;
    }
    if (!pending) return;
    const now = performance.now(); times.push(now); while (times.length > 10) times.shift();
    const info = { ...pending, roundtrip_ms: now - sent,
                   fps: times.length > 1 ? 1000 * (times.length - 1) / (now - times[0]) : undefined };
    const depth = parseNpy(ev.data);
    const k = pending.intrinsics && pending.intrinsics.K;  // the service's, where it says (else as it computes)
    const K = Array.isArray(k) ? [k[0][0], k[1][1], k[0][2], k[1][2]] : intrinsics(cam, depth.w, depth.h, scale);
    showResult(depth, grab, K, info, first); first = false; pending = null;
    $('depth-canvas').dataset.stream = String(info.frame + 1);
    inflight = false; sendFrame();
  };
  ws.onclose = (ev) => { if (state.ws === ws && !refused && ev.code !== 1000 && ev.code !== 1005) showError(`stream closed (${ev.code}) ${ev.reason}`); };
}
$('webcam').addEventListener('click', () => (state.stream ? stopWebcam() : startWebcam()));
$('temporal').addEventListener('change', () => { if (state.ws && state.ws.readyState === WebSocket.OPEN) state.ws.send(JSON.stringify({ temporal: $('temporal').value })); });

// ---- start ----
async function init() {
  try {
    const [models, maps] = await Promise.all([fetch('/v1/models').then((r) => r.json()), fetch('/v1/colormaps').then((r) => r.json())]);
    state.lut = maps; state.caps = models.capabilities; state.models = models.models;
    const sel = $('model');
    for (const m of models.models) {
      const o = document.createElement('option'); o.value = m.name;
      o.textContent = `${m.name} (${m.kind}, ${m.input_size.width}×${m.input_size.height})`; sel.appendChild(o);
    }
    sel.value = models.default;
    $('restore-label').hidden = !models.capabilities.perception.restore;
    drawColorbar(0, 1);
  } catch (err) { showError(`cannot reach the service: ${err}`); return; }
  initCloud();
  setState('idle');
}
init();
