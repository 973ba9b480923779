// The swarmsearch page: draws the swarm's world truth in 3D from the server's WebSocket messages
// (see sitl_bridge/web/pages.py for them). Frames: the bus speaks local NED metres; the scene is
// three.js's y-up: x = east, y = up (-down), z = -north.
import * as THREE from './vendor/three.module.js';

const TRAIL_POINTS = 600;        // positions kept per UAV trail / obstacle track / target track
const SILENT_AFTER_MS = 5000;    // a UAV with no new team message for this long (wall time here) is lost
const UAV_COLOURS = [0x4aa3ff, 0xffb347, 0xc77dff, 0x2ec4b6, 0xff6fb5, 0xf9f871, 0x9bf6ff, 0xff9f1c];
const UAV_FAILED_COLOUR = 0x555555;

const el = (id) => document.getElementById(id);
const state = {
  hello: null, world: null, team: {}, teamSeen: {}, origin: null, status: null,
  recording: null, replayIndex: 0, playing: true,
};

// ------------------------------------------------------------------ scene

const view = el('view');
let renderer = null;
try {
  renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
} catch (err) {
  el('detail').textContent = 'WebGL is not available in this browser: ' + err;
}
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x10141a);
const camera = new THREE.PerspectiveCamera(50, 1, 0.5, 5000);
scene.add(new THREE.HemisphereLight(0xffffff, 0x334455, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(1, 2, 1);
scene.add(sun);
if (renderer) view.appendChild(renderer.domElement);

const boxGroup = new THREE.Group();
const obstacleGroup = new THREE.Group();
const targetGroup = new THREE.Group();
const uavGroup = new THREE.Group();
scene.add(boxGroup, obstacleGroup, targetGroup, uavGroup);

const ned = (p) => new THREE.Vector3(p[1], -p[2], -p[0]);

let boxKey = '';
const orbit = { yaw: -0.7, pitch: 0.75, dist: 300, centre: new THREE.Vector3() };

function drawBox(box) {
  const key = box.join(',');
  if (key === boxKey) return;
  boxKey = key;
  boxGroup.clear();
  const [east, north, up] = box;
  const edges = new THREE.EdgesGeometry(new THREE.BoxGeometry(east, up, north));
  const frame = new THREE.LineSegments(edges, new THREE.LineBasicMaterial({ color: 0x6c7a89 }));
  frame.position.set(east / 2, up / 2, -north / 2);
  boxGroup.add(frame);
  const grid = new THREE.GridHelper(Math.max(east, north), 13, 0x3a4656, 0x252e3a);
  grid.position.set(Math.max(east, north) / 2, 0, -Math.max(east, north) / 2);
  boxGroup.add(grid);
  orbit.centre.set(east / 2, up / 4, -north / 2);
  orbit.dist = 1.6 * Math.max(east, north, up);
}

function spanOf(world) {
  // The box the world's content spans (metres, rounded up to 10 m) when the scenario is unknown.
  let east = 10, north = 10, up = 10;
  for (const list of [world.vehicles, world.targets, world.obstacles]) {
    for (const o of list) {
      const r = o.radius_m || 0;
      north = Math.max(north, o.pos_ned_m[0] + r);
      east = Math.max(east, o.pos_ned_m[1] + r);
      up = Math.max(up, -o.pos_ned_m[2] + r);
    }
  }
  return [east, north, up].map((v) => Math.ceil(v / 10) * 10);
}

function syncCount(group, n, make) {
  while (group.children.length < n) group.add(make(group.children.length));
  while (group.children.length > n) group.remove(group.children[group.children.length - 1]);
}

function trailLine(colour) {
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(TRAIL_POINTS * 3), 3));
  geometry.setDrawRange(0, 0);
  return new THREE.Line(geometry, new THREE.LineBasicMaterial({ color: colour }));
}

function pushTrail(line, v) {
  const attr = line.geometry.getAttribute('position');
  let n = line.geometry.drawRange.count;
  if (n > 0) {
    const last = new THREE.Vector3().fromBufferAttribute(attr, n - 1);
    if (last.distanceToSquared(v) < 0.04) return;
  }
  if (n === TRAIL_POINTS) {
    attr.array.copyWithin(0, 3);
    n -= 1;
  }
  attr.setXYZ(n, v.x, v.y, v.z);
  attr.needsUpdate = true;
  line.geometry.setDrawRange(0, n + 1);
  line.geometry.computeBoundingSphere();
}

function clearTrails() {
  for (const group of [uavGroup, obstacleGroup, targetGroup]) {
    for (const item of group.children) item.userData.trail.geometry.setDrawRange(0, 0);
  }
}

function makeObstacle() {
  const item = new THREE.Group();
  const body = new THREE.Mesh(new THREE.SphereGeometry(1, 24, 16),
    new THREE.MeshStandardMaterial({ color: 0x8a8f98, transparent: true, opacity: 0.75 }));
  const trail = trailLine(0xb0b6bf);
  item.add(body);
  item.userData = { body, trail };
  scene.add(trail);
  return item;
}

function makeTarget() {
  const item = new THREE.Group();
  const body = new THREE.Mesh(new THREE.ConeGeometry(2.5, 6, 16), new THREE.MeshStandardMaterial({ color: 0xe05555 }));
  body.position.set(0, 3, 0);
  const trail = trailLine(0xff8080);  // the target's world-truth track: shown once it has moved
  item.add(body);
  item.userData = { body, trail };
  scene.add(trail);
  return item;
}

function makeUav(i) {
  const colour = UAV_COLOURS[i % UAV_COLOURS.length];
  const item = new THREE.Group();
  const body = new THREE.Mesh(new THREE.OctahedronGeometry(4), new THREE.MeshStandardMaterial({ color: colour }));
  const trail = trailLine(colour);
  item.add(body);
  item.userData = { body, trail, colour };
  scene.add(trail);
  return item;
}

function noteTeam(team) {
  // When each UAV's team message last changed, on this page's wall clock.
  const now = performance.now();
  for (const [uav, msg] of Object.entries(team)) {
    const seen = state.teamSeen[uav];
    if (!seen || seen.seq !== msg.seq) state.teamSeen[uav] = { seq: msg.seq, atMs: now };
  }
}

function silentMs(uav) {
  const seen = state.teamSeen[uav];
  return seen ? performance.now() - seen.atMs : 0;
}

function uavFailed(uav) {
  const team = state.team[uav];
  if (!team) return false;  // never heard from: shown as (silent), not as failed
  if (team.status === 'failsafe') return true;
  // A searching UAV publishes every decision step; one that is starting (taking off), holding,
  // done or landing may be quiet for long.
  return team.status === 'searching' && !team.mission_complete && silentMs(uav) > SILENT_AFTER_MS;
}

function drawWorld(world) {
  drawBox(state.hello && state.hello.box_m ? state.hello.box_m : spanOf(world));
  syncCount(obstacleGroup, world.obstacles.length, makeObstacle);
  world.obstacles.forEach((o, k) => {
    const item = obstacleGroup.children[k];
    const p = ned(o.pos_ned_m);
    item.position.copy(p);
    item.userData.body.scale.setScalar(o.radius_m);
    const moving = Math.hypot(...o.vel_ned_m_s) > 1e-3;
    item.userData.trail.visible = moving;
    if (moving) pushTrail(item.userData.trail, p);
  });
  syncCount(targetGroup, world.targets.length, makeTarget);
  world.targets.forEach((t, k) => {
    const item = targetGroup.children[k];
    const p = ned(t.pos_ned_m);
    item.position.copy(p);
    item.userData.body.material.color.setHex(t.found ? 0x4cd964 : 0xe05555);
    pushTrail(item.userData.trail, p);  // its world-truth track (a static target's stays one point: nothing drawn)
  });
  const byIndex = [...world.vehicles].sort((a, b) => a.uav - b.uav);
  syncCount(uavGroup, byIndex.length, makeUav);
  byIndex.forEach((v, k) => {
    const item = uavGroup.children[k];
    const p = ned(v.pos_ned_m);
    item.position.copy(p);
    item.userData.body.material.color.setHex(uavFailed(v.uav) ? UAV_FAILED_COLOUR : item.userData.colour);
    pushTrail(item.userData.trail, p);
  });
  drawTable(byIndex, world);
  drawStatus(world);
}

// ------------------------------------------------------------------ text

function drawTable(vehicles, world) {
  const rows = vehicles.map((v) => {
    const team = state.team[v.uav];
    const failed = uavFailed(v.uav);
    const status = failed ? `FAILED (${team.status}, silent ${(silentMs(v.uav) / 1000).toFixed(0)} s)`
      : team ? team.status : (state.hello && state.hello.mode === 'replay' ? 'flying' : '(silent)');
    const knows = team ? `${team.targets_found.length}` : '-';
    const p = v.pos_ned_m;
    return `<tr class="${failed ? 'failed' : ''}" data-uav="${v.uav}"><td>${v.uav}</td><td>${status}</td>` +
      `<td>${p[1].toFixed(1)}</td><td>${p[0].toFixed(1)}</td><td>${(-p[2]).toFixed(1)}</td><td>${knows}</td></tr>`;
  });
  el('uav-rows').innerHTML = rows.join('');
}

function drawStatus(world) {
  const found = world.targets.filter((t) => t.found).length;
  const failed = world.vehicles.filter((v) => uavFailed(v.uav)).length;
  const mode = state.hello.mode === 'replay' ? 'replay of swarm' : 'swarm';
  el('status').textContent = `${mode} ${state.hello.swarm_id} · ${world.vehicles.length} UAVs · ` +
    `targets found ${found}/${world.targets.length}` + (failed ? ` · ${failed} failed` : '');
  if (state.origin === null) state.origin = state.hello.clock_origin_s ?? world.stamp_s;
  el('clock').textContent = `t = ${(world.stamp_s - state.origin).toFixed(1)} s`;
  const dropped = state.status ? Object.values(state.status.dropped).reduce((a, b) => a + b, 0) : 0;
  el('detail').textContent = `${world.obstacles.length} obstacles` + (dropped ? ` · ${dropped} messages dropped` : '');
}

function drawWaiting(status) {
  el('status').textContent = status.reason || `waiting for world truth on ${state.hello.world_key}`;
}

// ------------------------------------------------------------------ replay

function replayShow(index) {
  const worlds = state.recording;
  state.replayIndex = Math.max(0, Math.min(worlds.length - 1, index));
  el('slider').value = String(state.replayIndex);
  drawWorld(worlds[state.replayIndex]);
}

function replaySeek(index) {
  clearTrails();
  const from = Math.max(0, index - TRAIL_POINTS);
  for (let k = from; k < index; k += 1) drawWorld(state.recording[k]);
  replayShow(index);
}

let replayClock = null;  // {wall: ms, stamp: s} at the last (re)start of playing
function replayTick(nowMs) {
  if (!state.recording || !state.playing) return;
  const worlds = state.recording;
  if (replayClock === null) replayClock = { wall: nowMs, stamp: worlds[state.replayIndex].stamp_s };
  const want = replayClock.stamp + (nowMs - replayClock.wall) / 1000 * state.hello.speed;
  let k = state.replayIndex;
  while (k + 1 < worlds.length && worlds[k + 1].stamp_s <= want) {
    k += 1;
    if (k + 1 < worlds.length && worlds[k + 1].stamp_s <= want) drawWorld(worlds[k]);  // keep trails whole
  }
  if (k !== state.replayIndex) replayShow(k);
  if (k === worlds.length - 1) setPlaying(false);
}

function setPlaying(on) {
  state.playing = on;
  replayClock = null;
  el('play').textContent = on ? 'pause' : 'play';
}

function startReplay(message) {
  state.recording = message.worlds;
  el('replay').style.display = 'flex';
  el('slider').max = String(message.worlds.length - 1);
  el('speed').textContent = `x${state.hello.speed} · ${message.worlds.length} frames` +
    (message.refused ? ` · ${message.refused} refused` : '');
  el('slider').addEventListener('input', () => { setPlaying(false); replaySeek(Number(el('slider').value)); });
  el('play').addEventListener('click', () => {
    if (!state.playing && state.replayIndex === state.recording.length - 1) replaySeek(0);
    setPlaying(!state.playing);
  });
  replayShow(0);
}

// ------------------------------------------------------------------ messages

function onMessage(message) {
  switch (message.type) {
    case 'hello':
      state.hello = message;
      state.origin = null;
      el('status').textContent = `waiting for world truth on ${message.world_key}`;
      break;
    case 'world':
      state.world = message.world;
      state.team = message.team;
      noteTeam(message.team);
      drawWorld(message.world);
      break;
    case 'status':
      state.status = message;
      if (message.state === 'waiting') drawWaiting(message);
      break;
    case 'recording':
      startReplay(message);
      break;
    default:
      break;
  }
}

function connect() {
  const socket = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`);
  socket.onmessage = (event) => onMessage(JSON.parse(event.data));
  socket.onclose = () => {
    if (!state.recording) {
      el('status').textContent = 'lost the swarmsearch server: reconnecting ...';
      setTimeout(connect, 1000);
    }
  };
}

// ------------------------------------------------------------------ camera and loop

let drag = null;
view.addEventListener('pointerdown', (e) => { drag = { x: e.clientX, y: e.clientY }; });
window.addEventListener('pointerup', () => { drag = null; });
window.addEventListener('pointermove', (e) => {
  if (!drag) return;
  orbit.yaw -= (e.clientX - drag.x) * 0.005;
  orbit.pitch = Math.max(0.05, Math.min(1.5, orbit.pitch + (e.clientY - drag.y) * 0.005));
  drag = { x: e.clientX, y: e.clientY };
});
view.addEventListener('wheel', (e) => { orbit.dist = Math.max(20, orbit.dist * (e.deltaY > 0 ? 1.1 : 0.9)); });

function frame(nowMs) {
  replayTick(nowMs);
  if (renderer) {
    const w = view.clientWidth, h = view.clientHeight;
    if (renderer.domElement.width !== w || renderer.domElement.height !== h) {
      renderer.setSize(w, h, false);
      camera.aspect = w / Math.max(1, h);
      camera.updateProjectionMatrix();
    }
    const c = orbit.centre;
    camera.position.set(c.x + orbit.dist * Math.cos(orbit.pitch) * Math.sin(orbit.yaw),
      c.y + orbit.dist * Math.sin(orbit.pitch), c.z + orbit.dist * Math.cos(orbit.pitch) * Math.cos(orbit.yaw));
    camera.lookAt(c);
    renderer.render(scene, camera);
  }
  requestAnimationFrame(frame);
}

// What the page draws, for tests and the console: points in each target's track.
window.swarmsearchView = {
  targetTrackPoints: () => targetGroup.children.map((item) => item.userData.trail.geometry.drawRange.count),
};

connect();
requestAnimationFrame(frame);
