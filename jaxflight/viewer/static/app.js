// jaxflight viewer page: live flight (jaxflight fly) and replay (jaxflight view) in one page.
//
// Frames: jaxflight's world is x North, y West, z Up and its body frame x forward, y port, z up
// (quaternions w, x, y, z body -> world). three.js is y-up, so both are drawn through the proper
// rotation M: (x, y, z) -> (x, z, -y); a quaternion (w, v) becomes (w, M v).
import * as THREE from './three/three.module.js';

const $ = (id) => document.getElementById(id);
const AXES = ['aileron', 'elevator', 'rudder', 'flap'];
const OUTCOME_COLORS = { nominal: '#3cb44b', stall: '#f58231', ground: '#e6194b', load_factor: '#911eb4',
  nonfinite: '#ffe119' };
const OUTCOME_LABELS = { nominal: 'nominal', stall: 'stall', ground: 'ground contact', load_factor: 'load factor',
  nonfinite: 'non-finite' };

function v3(a) { return new THREE.Vector3(a[0], a[2], -a[1]); }           // world / body vector -> three
function quat(q) { return new THREE.Quaternion(q[1], q[3], -q[2], q[0]); }  // (w, x, y, z) -> three (x, y, z, w)
const clamp = (x, lo, hi) => Math.min(Math.max(x, lo), hi);

function showError(text) { const e = $('error'); e.textContent = text; e.hidden = !text; }

// ------------------------------------------------------------------------------------------ scene

let renderer;
try {
  renderer = new THREE.WebGLRenderer({ canvas: $('scene'), antialias: true, preserveDrawingBuffer: true });
} catch (err) {
  showError('WebGL is not available in this browser: ' + err.message);
  throw err;
}
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
const scene = new THREE.Scene();
const SKY = new THREE.Color('#8fb5dc');
scene.background = SKY;
scene.fog = new THREE.Fog(SKY, 2500, 14000);
const camera = new THREE.PerspectiveCamera(60, 1, 0.3, 30000);
scene.add(new THREE.HemisphereLight('#dfeeff', '#4a5a3a', 1.6));
const sun = new THREE.DirectionalLight('#ffffff', 1.8);
sun.position.set(-0.4, 1.0, 0.3);
scene.add(sun);

// Ground: a large plane, a 100 m grid and a 1 km grid that follow the aircraft (snapped to their
// cells, so they look fixed to the ground), and a runway at the world origin along north.
const ground = new THREE.Mesh(new THREE.PlaneGeometry(60000, 60000),
  new THREE.MeshLambertMaterial({ color: '#6f8f52' }));
ground.rotation.x = -Math.PI / 2;
scene.add(ground);
const grid100 = new THREE.GridHelper(4000, 40, '#4f6a3a', '#5d7a45');
grid100.position.y = 0.05;
const grid1k = new THREE.GridHelper(40000, 40, '#3d5530', '#3d5530');
grid1k.position.y = 0.1;
scene.add(grid100, grid1k);
const runway = new THREE.Mesh(new THREE.PlaneGeometry(1200, 30), new THREE.MeshLambertMaterial({ color: '#55585c' }));
runway.rotation.x = -Math.PI / 2;
runway.position.y = 0.15;
scene.add(runway);
for (let k = -5; k <= 5; k++) {  // centreline marks
  const m = new THREE.Mesh(new THREE.PlaneGeometry(30, 1), new THREE.MeshBasicMaterial({ color: '#e8e8e8' }));
  m.rotation.x = -Math.PI / 2; m.position.set(k * 100, 0.2, 0); scene.add(m);
}
// A few towers on a 2 km lattice for a sense of height and speed.
const towerGeo = new THREE.CylinderGeometry(4, 6, 60, 8);
const towerMat = new THREE.MeshLambertMaterial({ color: '#b05a3c' });
for (let i = -6; i <= 6; i++) for (let j = -6; j <= 6; j++) {
  if ((i + j) % 2 !== 0 || (i === 0 && j === 0)) continue;
  const t = new THREE.Mesh(towerGeo, towerMat); t.position.set(i * 2000, 30, j * 2000); scene.add(t);
}
function followGround(p) {
  grid100.position.x = Math.round(p.x / 100) * 100; grid100.position.z = Math.round(p.z / 100) * 100;
  grid1k.position.x = Math.round(p.x / 1000) * 1000; grid1k.position.z = Math.round(p.z / 1000) * 1000;
  ground.position.x = p.x; ground.position.z = p.z;
}

// ------------------------------------------------------------------------------------------ aircraft

// One group per aircraft; elements drawn from the server's geometry (viewer/geometry.py).
function buildAircraft(geo, tint) {
  const group = new THREE.Group();
  const base = new THREE.MeshStandardMaterial({ color: tint || '#e9edf2', roughness: 0.6, metalness: 0.1,
    side: THREE.DoubleSide });
  const surf = new THREE.MeshStandardMaterial({ color: tint ? new THREE.Color(tint).offsetHSL(0, 0, -0.15) : '#f0a040',
    roughness: 0.6, side: THREE.DoubleSide });
  const parts = [];
  const h = geo.hinge_fraction;
  for (const e of geo.elements) {
    const holder = new THREE.Group();
    holder.position.copy(v3(e.r));
    const part = { e, holder, hinge: null, meshes: [] };
    if (e.kind === 'panel') {
      const thick = Math.max(0.04, 0.03 * e.chord);
      const moving = e.deflection_mix.some((x) => x !== 0);
      const fixedLen = moving ? (1 - h) * e.chord : e.chord;
      const fixed = new THREE.Mesh(new THREE.BoxGeometry(fixedLen, thick, e.span), base.clone());
      fixed.position.x = moving ? h * e.chord / 2 : 0;
      holder.add(fixed); part.meshes.push(fixed);
      if (moving) {
        const hinge = new THREE.Group();
        hinge.position.x = -e.chord / 2 + h * e.chord;
        const flap = new THREE.Mesh(new THREE.BoxGeometry(h * e.chord, thick * 0.8, e.span * 0.98), surf.clone());
        flap.position.x = -h * e.chord / 2;
        hinge.add(flap); holder.add(hinge); part.hinge = hinge; part.meshes.push(flap);
      }
    } else if (e.kind === 'box') {
      const m = new THREE.Mesh(new THREE.BoxGeometry(...e.size), base.clone());
      holder.add(m); part.meshes.push(m);
    } else {  // body along x
      const [len, wid] = e.size;
      const m = new THREE.Mesh(new THREE.CapsuleGeometry(wid / 2, Math.max(len - wid, 0.01), 6, 12), base.clone());
      m.rotation.z = Math.PI / 2;
      holder.add(m); part.meshes.push(m);
    }
    group.add(holder);
    parts.push(part);
  }
  const aircraft = { group, parts, geo };
  poseSurfaces(aircraft, null, false);
  return aircraft;
}

// Orientation of each element for the current controls: incidence + incidence mix, and the
// trailing-edge surface turned by the clipped deflection mix (+ = trailing edge down).
function poseSurfaces(ac, controls, stalled) {
  const u = AXES.map((k) => (controls && Number.isFinite(controls[k]) ? controls[k] : 0));
  const maxDefl = ac.geo.drawn_deflection_deg * Math.PI / 180;
  for (const p of ac.parts) {
    const e = p.e;
    if (e.kind === 'panel') {
      const inc = e.incidence + e.incidence_mix.reduce((s, m, k) => s + m * u[k], 0);
      const d = e.dihedral;
      const n = [Math.sin(inc), Math.cos(inc) * Math.sin(d), Math.cos(inc) * Math.cos(d)];
      const c = [Math.cos(inc), -Math.sin(inc) * Math.sin(d), -Math.sin(inc) * Math.cos(d)];
      const s = [c[1] * n[2] - c[2] * n[1], c[2] * n[0] - c[0] * n[2], c[0] * n[1] - c[1] * n[0]];  // c x n
      const m = new THREE.Matrix4().makeBasis(v3(c), v3(n), v3(s));
      p.holder.quaternion.setFromRotationMatrix(m);
      if (p.hinge) {
        const defl = clamp(e.deflection_mix.reduce((acc, mix, k) => acc + mix * u[k], 0), -1, 1);
        p.hinge.rotation.z = defl * maxDefl;
      }
    }
    if (e.stall_warning) {
      for (const mesh of p.meshes) mesh.material.emissive = new THREE.Color(stalled ? '#aa0000' : '#000000');
    }
  }
}

function setPose(ac, position, q) {
  ac.group.position.copy(v3(position));
  ac.group.quaternion.copy(quat(q));
}

// ------------------------------------------------------------------------------------------ cameras

let viewMode = 'chase';
const chase = { pos: null, dir: new THREE.Vector3(1, 0, 0) };
function updateCamera(ac, dt) {
  const p = ac.group.position;
  const q = ac.group.quaternion;
  const size = Math.max(ac.geo.span, ac.geo.length, 4);
  for (const part of ac.parts) if (part.e.kind === 'body') part.holder.visible = viewMode !== 'cockpit';
  $('boresight').hidden = viewMode !== 'cockpit';
  if (viewMode === 'cockpit') {
    camera.position.copy(new THREE.Vector3(0.15 * ac.geo.length, 0.5, 0).applyQuaternion(q).add(p));
    // the camera looks along its -z with +y up; turn it to look along body x (three local +x)
    camera.quaternion.copy(q).multiply(new THREE.Quaternion().setFromAxisAngle(new THREE.Vector3(0, 1, 0), -Math.PI / 2));
    camera.near = 0.1;
  } else {
    const fwd = new THREE.Vector3(1, 0, 0).applyQuaternion(q);
    fwd.y = 0;
    if (fwd.lengthSq() > 1e-6) fwd.normalize(); else fwd.copy(chase.dir);
    const k = 1 - Math.exp(-3 * Math.max(dt, 0));
    chase.dir.lerp(fwd, chase.pos ? k : 1).normalize();
    const target = p.clone().addScaledVector(chase.dir, -1.9 * size).add(new THREE.Vector3(0, 0.4 * size, 0));
    if (!chase.pos) chase.pos = target.clone(); else chase.pos.lerp(target, 1 - Math.exp(-6 * Math.max(dt, 0)));
    camera.position.copy(chase.pos);
    if (camera.position.y < 1) camera.position.y = 1;
    camera.up.set(0, 1, 0);
    camera.lookAt(p);
    camera.near = 0.3;
  }
  camera.updateProjectionMatrix();
  followGround(p);
}

function resize() {
  const w = window.innerWidth, h = window.innerHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();

$('btn-view').addEventListener('click', () => toggleView());
function toggleView() {
  viewMode = viewMode === 'chase' ? 'cockpit' : 'chase';
  $('btn-view').textContent = 'view: ' + viewMode;
}
$('btn-help').addEventListener('click', () => { $('help').hidden = !$('help').hidden; });

// ------------------------------------------------------------------------------------------ HUD

const FORMAT = { airspeed: 1, altitude: 1, vertical_speed: 1, alpha_deg: 1, beta_deg: 1, pitch_deg: 1, roll_deg: 1,
  heading_deg: 0, yaw_rate_dps: 1, load_factor: 2, elevator: 2, aileron: 2, rudder: 2, flap: 2, time: 2,
  time_scale: 2 };
function setHud(name, value, text) {
  const el = $('hud-' + name);
  if (!el) return;
  const ok = value !== null && value !== undefined && Number.isFinite(value);
  el.dataset.value = ok ? String(value) : '';
  el.textContent = text !== undefined ? text : (ok ? value.toFixed(FORMAT[name] ?? 1) : '-');
}
function updateHud(hud, extra) {
  for (const k of Object.keys(FORMAT)) if (k in hud) setHud(k, hud[k]);
  if (Number.isFinite(hud.heading_deg)) setHud('heading_deg', hud.heading_deg, String(Math.round(hud.heading_deg) % 360).padStart(3, '0'));
  if ('throttle' in hud) setHud('throttle', hud.throttle, Number.isFinite(hud.throttle) ? (100 * hud.throttle).toFixed(1) : '-');
  setHud('time', extra.time);
  setHud('time_scale', extra.time_scale);
  $('banner-stall').hidden = !hud.stall;
  const bars = $('surfaces');
  if (bars.childElementCount === 0) {
    for (const k of ['throttle', 'elevator', 'aileron', 'rudder', 'flap']) {
      const label = document.createElement('span'); label.textContent = k;
      const bar = document.createElement('div'); bar.className = 'bar'; bar.id = 'bar-' + k;
      bar.append(document.createElement('i'), document.createElement('b'));
      bars.append(label, bar);
    }
  }
  for (const k of ['throttle', 'elevator', 'aileron', 'rudder', 'flap']) {
    const fill = $('bar-' + k).firstChild;
    const v = hud[k];
    if (!Number.isFinite(v)) { fill.style.left = fill.style.width = '0'; continue; }
    if (k === 'throttle') { fill.style.left = '0'; fill.style.width = (100 * clamp(v, 0, 1)) + '%'; }
    else { const x = 50 + 50 * clamp(v, -1, 1); fill.style.left = Math.min(50, x) + '%'; fill.style.width = Math.abs(x - 50) + '%'; }
  }
}
function status(text) { const b = $('banner-status'); b.textContent = text || ''; b.hidden = !text; }

// ------------------------------------------------------------------------------------------ fly mode

function startFly(config) {
  document.querySelectorAll('.view-only').forEach((e) => { e.hidden = true; });
  $('hud-title').textContent = `${config.geometry.name}: live (${config.fly.integrator}, dt ${config.fly.dt} s)`;
  const ac = buildAircraft(config.geometry);
  scene.add(ac.group);
  const trim = config.fly.trim.controls;
  const ranges = config.fly.control_ranges;
  const pilot = { pitch: 0, roll: 0, yaw: 0, throttle: trim.throttle, flap: trim.flap };
  let last = null, ws = null, sent = {}, lastSend = 0, paused = false, timeScale = 1;
  const keys = new Set();

  function connect() {
    ws = new WebSocket(`ws://${location.host}/ws`);
    ws.onopen = () => { $('conn').textContent = 'connected'; $('conn').classList.add('ok'); sent = {}; };
    ws.onclose = () => { $('conn').textContent = 'disconnected: retrying'; $('conn').classList.remove('ok');
      setTimeout(connect, 1000); };
    ws.onmessage = (ev) => {
      const msg = JSON.parse(ev.data);
      if (msg.type === 'state') {
        last = msg;
        paused = msg.paused; timeScale = msg.time_scale;
        $('btn-pause').textContent = paused ? 'resume' : 'pause';
        $('sel-scale').value = String(timeScale);
        if (msg.resets !== pilot.resets) {  // a reset (from any page): the stick centres, throttle/flap to trim
          pilot.resets = msg.resets; pilot.pitch = pilot.roll = pilot.yaw = 0;
          pilot.throttle = msg.controls.throttle; pilot.flap = msg.controls.flap; sent = {};
        }
      } else if (msg.type === 'error') {
        showError('server: ' + msg.message);
        setTimeout(() => showError(''), 4000);
      }
    };
  }
  connect();
  const send = (obj) => { if (ws && ws.readyState === 1) ws.send(JSON.stringify(obj)); };
  const reset = () => { send({ type: 'reset' }); };
  const setPaused = (p) => send({ type: 'pause', paused: p });
  const setScale = (s) => send({ type: 'time_scale', value: clamp(s, ...config.fly.time_scale_range) });
  $('btn-pause').addEventListener('click', () => setPaused(!paused));
  $('btn-reset').addEventListener('click', reset);
  $('sel-scale').addEventListener('change', (ev) => setScale(Number(ev.target.value)));

  const HANDLED = new Set(['ArrowUp', 'ArrowDown', 'ArrowLeft', 'ArrowRight', 'PageUp', 'PageDown']);
  window.addEventListener('keydown', (ev) => {
    if (ev.target && ev.target.tagName === 'SELECT') return;
    const k = ev.key.length === 1 ? ev.key.toLowerCase() : ev.key;
    if (HANDLED.has(k)) ev.preventDefault();
    if (ev.repeat) return;
    keys.add(k);
    if (k === 'r') reset();
    else if (k === 'p') setPaused(!paused);
    else if (k === 'v') toggleView();
    else if (k === 'h') $('help').hidden = !$('help').hidden;
    else if (k === ',') setScale(timeScale / 2);
    else if (k === '.') setScale(timeScale * 2);
    else if (k === ']') pilot.flap = clamp(Math.round(pilot.flap) + 1, -1, 1);
    else if (k === '[') pilot.flap = clamp(Math.round(pilot.flap) - 1, -1, 1);
  });
  window.addEventListener('keyup', (ev) => { keys.delete(ev.key.length === 1 ? ev.key.toLowerCase() : ev.key); });
  window.addEventListener('blur', () => keys.clear());

  // Key-driven stick: held keys move it towards full deflection, released it returns to centre.
  function approach(x, target, dt) {
    const rate = target === 0 ? 3.0 : 1.5;  // per second
    return x + clamp(target - x, -rate * dt, rate * dt);
  }
  function pilotInput(dt) {
    const has = (a) => a.some((k) => keys.has(k));
    let pitch = (has(['ArrowUp']) ? 1 : 0) - (has(['ArrowDown']) ? 1 : 0);  // + = stick forward = elevator + (nose down)
    let roll = (has(['ArrowRight']) ? 1 : 0) - (has(['ArrowLeft']) ? 1 : 0);
    let yaw = (has(['c']) ? 1 : 0) - (has(['x']) ? 1 : 0);
    let thr = (has(['PageUp', '+', '=']) ? 1 : 0) - (has(['PageDown', '-']) ? 1 : 0);
    pilot.pitch = approach(pilot.pitch, pitch, dt);
    pilot.roll = approach(pilot.roll, roll, dt);
    pilot.yaw = approach(pilot.yaw, yaw, dt);
    pilot.throttle = clamp(pilot.throttle + 0.4 * thr * dt, 0, 1);
    const pads = navigator.getGamepads ? navigator.getGamepads() : [];
    for (const gp of pads) {
      if (!gp || !gp.connected || gp.axes.length < 2) continue;
      const dz = (x) => (Math.abs(x) < 0.08 ? 0 : x);
      if (dz(gp.axes[0])) pilot.roll = dz(gp.axes[0]);
      if (dz(gp.axes[1])) pilot.pitch = -dz(gp.axes[1]);  // stick pushed forward reads -1: nose down
      if (gp.axes.length > 2 && dz(gp.axes[2])) pilot.yaw = dz(gp.axes[2]);
      const trig = (i) => (gp.buttons[i] ? gp.buttons[i].value : 0);
      pilot.throttle = clamp(pilot.throttle + 0.4 * (trig(7) - trig(6)) * dt, 0, 1);
      break;
    }
    const cmd = {
      throttle: clamp(pilot.throttle, ...ranges.throttle),
      elevator: clamp(trim.elevator + pilot.pitch, ...ranges.elevator),
      aileron: clamp(trim.aileron + pilot.roll, ...ranges.aileron),
      rudder: clamp(trim.rudder + pilot.yaw, ...ranges.rudder),
      flap: clamp(pilot.flap, ...ranges.flap),
    };
    const now = performance.now();
    const changed = Object.keys(cmd).some((k) => sent[k] === undefined || Math.abs(cmd[k] - sent[k]) > 1e-4);
    if (changed && now - lastSend > 40) { send({ type: 'controls', ...cmd }); sent = cmd; lastSend = now; }
  }

  let prev = performance.now();
  function frame(now) {
    const dt = Math.min((now - prev) / 1000, 0.1); prev = now;
    pilotInput(dt);
    if (last) {
      setPose(ac, last.position, last.quaternion);
      poseSurfaces(ac, last.controls, last.hud.stall);
      updateHud(last.hud, { time: last.t, time_scale: last.time_scale });
      status(last.diverged ? 'SIMULATION DIVERGED: press R to reset' : last.ground ? 'GROUND CONTACT: press R to reset'
        : last.paused ? 'PAUSED (P)' : '');
      updateCamera(ac, dt);
      document.body.dataset.ready = '1';
    }
    renderer.render(scene, camera);
    requestAnimationFrame(frame);
  }
  requestAnimationFrame(frame);
}

// ------------------------------------------------------------------------------------------ view mode

function startView(config, data) {
  document.querySelectorAll('.fly-only').forEach((e) => { e.hidden = true; });
  document.querySelectorAll('.view-only').forEach((e) => { e.hidden = false; });
  $('conn').hidden = true;
  $('hud-title').textContent = data.title || `replay (${data.kind})`;
  if (data.sources.airspeed === 'kinematic') $('hud-airspeed-label').textContent = 'ground speed';
  if (data.sources.alpha_deg === 'kinematic') $('hud-alpha_deg-label').textContent = 'angle of attack (kin.)';
  const S = data.lanes.length, T = data.time.length;
  const crafts = [], trails = [];
  for (let i = 0; i < S; i++) {
    const color = OUTCOME_COLORS[data.lanes[i].outcome];
    const ac = buildAircraft(config.geometry, color);
    scene.add(ac.group); crafts.push(ac);
    const pts = new Float32Array(T * 3);
    for (let k = 0; k < T; k++) {
      const p = data.position[i][k] || data.position[i][Math.max(k - 1, 0)] || [0, 0, 0];
      pts[3 * k] = p[0]; pts[3 * k + 1] = p[2]; pts[3 * k + 2] = -p[1];
    }
    const g = new THREE.BufferGeometry(); g.setAttribute('position', new THREE.BufferAttribute(pts, 3));
    const line = new THREE.Line(g, new THREE.LineBasicMaterial({ color, transparent: true, opacity: 0.85 }));
    scene.add(line); trails.push(line);
  }
  // legend and lane list
  const legend = $('legend');
  for (const [o, n] of Object.entries(data.outcomes)) {
    if (!n && o === 'nonfinite') continue;
    const sw = document.createElement('span'); sw.className = 'swatch'; sw.style.background = OUTCOME_COLORS[o];
    const name = document.createElement('span'); name.textContent = OUTCOME_LABELS[o];
    const count = document.createElement('span'); count.textContent = n;
    legend.append(sw, name, count);
  }
  let selected = 0;
  const list = $('lane-list');
  data.lanes.forEach((lane, i) => {
    const row = document.createElement('div'); row.className = 'lane'; row.dataset.index = i; row.id = 'lane-' + i;
    row.innerHTML = `<span class="swatch" style="background:${OUTCOME_COLORS[lane.outcome]}"></span>` +
      `<span>lane ${lane.lane}</span><span class="ev">${lane.events.join(', ') || 'nominal'}</span>`;
    row.addEventListener('click', () => select(i));
    list.append(row);
  });
  function select(i) {
    selected = i;
    list.querySelectorAll('.lane').forEach((r) => r.classList.toggle('selected', Number(r.dataset.index) === i));
    crafts.forEach((c, j) => { c.group.scale.setScalar(j === i ? 1.0 : 0.85); });
    trails.forEach((t, j) => { t.material.opacity = j === i ? 1.0 : 0.35; });
    chase.pos = null;
    $('hud-title').textContent = `${data.title || data.kind}: lane ${data.lanes[i].lane} (${OUTCOME_LABELS[data.lanes[i].outcome]})`;
  }
  select(0);

  const slider = $('slider');
  slider.max = String(T - 1);
  let t = data.time[0], playing = false, speed = 1;
  const tEnd = data.time[T - 1];
  const index = (time) => {  // last record at or before time
    let lo = 0, hi = T - 1;
    while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (data.time[mid] <= time) lo = mid; else hi = mid - 1; }
    return lo;
  };
  slider.addEventListener('input', () => { t = data.time[Number(slider.value)]; });
  const setPlaying = (p) => { playing = p; $('btn-play').textContent = playing ? 'pause' : 'play'; };
  $('btn-play').addEventListener('click', () => { if (t >= tEnd) t = data.time[0]; setPlaying(!playing); });
  $('sel-speed').addEventListener('change', (ev) => { speed = Number(ev.target.value); });
  window.addEventListener('keydown', (ev) => {
    if (ev.target === slider) return;
    const k = ev.key.length === 1 ? ev.key.toLowerCase() : ev.key;
    if (k === ' ') { ev.preventDefault(); $('btn-play').click(); }
    else if (k === 'v') toggleView();
    else if (k === 'ArrowDown' || k === 'ArrowUp') { ev.preventDefault(); select((selected + (k === 'ArrowDown' ? 1 : S - 1)) % S); }
  });

  function lerpState(i, time) {
    const k = index(time), k1 = Math.min(k + 1, T - 1);
    const span = data.time[k1] - data.time[k];
    const w = span > 0 ? clamp((time - data.time[k]) / span, 0, 1) : 0;
    const p0 = data.position[i][k], p1 = data.position[i][k1] || p0;
    const q0 = data.quaternion[i][k], q1 = data.quaternion[i][k1] || q0;
    if (!p0 || !q0) return null;
    const p = p0.map((x, j) => x + w * (p1[j] - x));
    let q = q0.map((x, j) => x + w * (q1[j] - x));
    const n = Math.hypot(...q) || 1; q = q.map((x) => x / n);
    return { k, p, q };
  }
  let prev = performance.now();
  function frame(now) {
    const dt = Math.min((now - prev) / 1000, 0.1); prev = now;
    if (playing) { t += dt * speed; if (t >= tEnd) { t = tEnd; setPlaying(false); } slider.value = String(index(t)); }
    for (let i = 0; i < S; i++) {
      const s = lerpState(i, t);
      crafts[i].group.visible = !!s;
      if (s) { setPose(crafts[i], s.p, s.q); }
      const stall = data.hud.stall ? data.hud.stall[i][index(t)] > 0.5 : false;
      poseSurfaces(crafts[i], null, stall);
      trails[i].geometry.setDrawRange(0, index(t) + 1);
    }
    const k = index(t);
    const hud = {};
    for (const [name, series] of Object.entries(data.hud)) hud[name] = series[selected][k];
    hud.stall = data.hud.stall ? hud.stall > 0.5 : false;
    for (const c of ['throttle', 'elevator', 'aileron', 'rudder', 'flap']) hud[c] = NaN;
    updateHud(hud, { time: data.time[k], time_scale: speed });
    $('replay-time').textContent = `${t.toFixed(2)} s`;
    $('replay-time').dataset.value = String(data.time[k]);
    const lane = data.lanes[selected];
    status(k === T - 1 && lane.outcome !== 'nominal' ? `lane ${lane.lane}: ${lane.events.join(', ')}` : '');
    if (crafts[selected].group.visible) updateCamera(crafts[selected], dt);
    renderer.render(scene, camera);
    document.body.dataset.ready = '1';
    requestAnimationFrame(frame);
  }
  requestAnimationFrame(frame);
}

// ------------------------------------------------------------------------------------------ start

async function main() {
  const config = await (await fetch('/api/config')).json();
  document.body.dataset.mode = config.mode;
  if (config.mode === 'fly') startFly(config);
  else {
    const res = await fetch('/api/replay');
    if (!res.ok) { showError('could not load the replay: ' + (await res.text())); return; }
    startView(config, await res.json());
  }
}
main().catch((err) => showError(String(err)));
