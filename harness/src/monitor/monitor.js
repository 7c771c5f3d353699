// The kitefmu monitor page: server-sent events in, a canvas and a table out, two buttons.
'use strict';

const monitor = { setup: null, state: null, track: [], updates: 0, connected: false };
window.monitor = monitor;

const $ = (id) => document.getElementById(id);

// The token: from the address's fragment (#token=...), which no request carries, or typed.
const tokenField = $('token');
(() => {
  const match = location.hash.match(/token=([^&]+)/);
  if (match) {
    sessionStorage.setItem('kitefmu-token', decodeURIComponent(match[1]));
    // Out of the address bar and the history.
    history.replaceState(null, '', location.pathname + location.search);
  }
  tokenField.value = sessionStorage.getItem('kitefmu-token') || '';
  tokenField.addEventListener('change', () => sessionStorage.setItem('kitefmu-token', tokenField.value));
})();

const fixed = (x, digits, unit) => (x === null || x === undefined) ? '–' : x.toFixed(digits) + (unit || '');
const yesNo = (x) => (x === null || x === undefined) ? '–' : (x ? 'yes' : 'no');

function mark(id, text, bad) {
  const cell = $(id);
  cell.textContent = text;
  cell.classList.toggle('bad', !!bad);
}

function showState(s) {
  $('t').textContent = fixed(s.t, 2);
  const adapter = monitor.setup && monitor.setup.adapter;
  if (adapter) {
    mark('link', s.link_ok === null ? '–' : (s.link_ok ? 'OK' : 'STALE / LOST'), s.link_ok === false);
    mark('armed', yesNo(s.armed), s.armed === false);
    mark('failsafe', s.failsafe ? 'ACTIVE' : yesNo(s.failsafe), !!s.failsafe);
    mark('state_age', fixed(s.state_age_ms, 1, ' ms'), false);
    mark('bad_frames', `${fixed(s.bad_frames, 0)} / ${fixed(s.device_bad_frames, 0)}`, false);
    mark('u_applied', fixed(s.u_applied, 3), false);
  } else {
    for (const id of ['link', 'armed', 'failsafe', 'state_age', 'bad_frames', 'u_applied']) mark(id, 'simulated', false);
  }
  // In neutral the kite gets 0, whatever the controller computes.
  mark('u', s.control.neutral ? `0.000 (controller ${fixed(s.u, 3)})` : fixed(s.u, 3), s.control.neutral);
  mark('delay', s.delay === null ? '–' : `${(s.delay * 1000).toFixed(0)} ms` +
    (s.delay_confidence === null ? '' : ` (p ${s.delay_confidence.toFixed(2)})`), false);
  mark('laps', s.laps === null ? '–' : String(s.laps), false);
  mark('cross_track', fixed(s.cross_track_deg, 2, '°'), false);
  mark('cross_track_rms', s.cross_track_rms_deg === null ? 'settling' : fixed(s.cross_track_rms_deg, 2, '°'), false);
  mark('jitter', `${fixed(s.jitter_p50_ms, 2)} / ${fixed(s.jitter_p99_ms, 2)} ms`, false);
  mark('overruns', String(s.overruns), s.overruns > 0);
  mark('clients', String(s.clients), false);
  const c = s.control;
  $('control-state').textContent = c.neutral
    ? 'steering: NEUTRAL (held by the monitor)' + (adapter ? ', motor disarmed' : '')
    : 'steering: controller';
  $('control-state').classList.toggle('bad', c.neutral);
  let holder = c.token_required ? 'control: token holders' : 'control: this machine (localhost)';
  if (c.last) {
    holder += `; last: ${c.last.action} by ${c.last.by}`;
    if (c.last.in_force_from !== null) holder += `, in force from t = ${c.last.in_force_from.toFixed(2)} s`;
    else if (c.last.refused !== null) holder += `, refused: ${c.last.refused}`;
    else holder += ', pending';
  }
  $('control-holder').textContent = holder;
  $('ended').textContent = s.ended ? `run ended: ${s.ended}` : '';
}

// The wind window: azimuth across, elevation up, one scale for both (degrees).
const canvas = $('window');
function bounds() {
  const points = [];
  if (monitor.setup && monitor.setup.path) points.push(...monitor.setup.path);
  for (const p of monitor.track) points.push([p[1], p[2]]);
  const s = monitor.state;
  if (s) for (const p of [s.kite, s.predicted, s.target]) if (p) points.push(p);
  if (points.length === 0) return { az0: -40, az1: 40, el0: 0, el1: 50 };
  let az0 = Infinity, az1 = -Infinity, el0 = Infinity, el1 = -Infinity;
  for (const [az, el] of points) {
    az0 = Math.min(az0, az); az1 = Math.max(az1, az);
    el0 = Math.min(el0, el); el1 = Math.max(el1, el);
  }
  const margin = Math.max(3, 0.12 * Math.max(az1 - az0, el1 - el0));
  return { az0: az0 - margin, az1: az1 + margin, el0: el0 - margin, el1: el1 + margin };
}

function draw() {
  const ratio = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== Math.round(w * ratio) || canvas.height !== Math.round(h * ratio)) {
    canvas.width = Math.round(w * ratio);
    canvas.height = Math.round(h * ratio);
  }
  const g = canvas.getContext('2d');
  g.setTransform(ratio, 0, 0, ratio, 0, 0);
  g.fillStyle = '#fff';
  g.fillRect(0, 0, w, h);
  const b = bounds();
  const scale = Math.min(w / (b.az1 - b.az0), h / (b.el1 - b.el0));
  const cx = (b.az0 + b.az1) / 2, cy = (b.el0 + b.el1) / 2;
  const x = (az) => w / 2 + (az - cx) * scale;
  const y = (el) => h / 2 - (el - cy) * scale;
  // Grid every 10 degrees, labelled.
  g.strokeStyle = '#bbb'; g.lineWidth = 1; g.fillStyle = '#333'; g.font = '600 12px system-ui, sans-serif';
  const az0 = cx - w / 2 / scale, az1 = cx + w / 2 / scale, el0 = cy - h / 2 / scale, el1 = cy + h / 2 / scale;
  for (let a = Math.ceil(az0 / 10) * 10; a <= az1; a += 10) {
    g.beginPath(); g.moveTo(x(a), 0); g.lineTo(x(a), h); g.stroke();
    g.fillText(`${a}°`, x(a) + 2, h - 4);
  }
  for (let e = Math.ceil(el0 / 10) * 10; e <= el1; e += 10) {
    g.beginPath(); g.moveTo(0, y(e)); g.lineTo(w, y(e)); g.stroke();
    g.fillText(`${e}°`, 2, y(e) - 2);
  }
  if (el0 < 0) { g.strokeStyle = '#000'; g.lineWidth = 3; g.beginPath(); g.moveTo(0, y(0)); g.lineTo(w, y(0)); g.stroke(); }
  const line = (points, colour, width) => {
    if (points.length < 2) return;
    g.strokeStyle = colour; g.lineWidth = width; g.lineJoin = 'round';
    g.beginPath(); g.moveTo(x(points[0][0]), y(points[0][1]));
    for (const p of points) g.lineTo(x(p[0]), y(p[1]));
    g.stroke();
  };
  if (monitor.setup && monitor.setup.path) line(monitor.setup.path, '#8a8a8a', 5);
  line(monitor.track.map((p) => [p[1], p[2]]), '#0040d0', 3);
  const s = monitor.state;
  if (!s) return;
  if (s.target) {
    const [tx, ty] = [x(s.target[0]), y(s.target[1])];
    g.fillStyle = '#008000'; g.strokeStyle = '#000'; g.lineWidth = 2;
    g.beginPath(); g.moveTo(tx, ty - 9); g.lineTo(tx + 9, ty); g.lineTo(tx, ty + 9); g.lineTo(tx - 9, ty); g.closePath(); g.fill(); g.stroke();
  }
  if (s.predicted) {
    g.strokeStyle = '#e06000'; g.lineWidth = 4;
    g.beginPath(); g.arc(x(s.predicted[0]), y(s.predicted[1]), 9, 0, 2 * Math.PI); g.stroke();
  }
  if (s.kite) {
    g.fillStyle = '#000';
    g.beginPath(); g.arc(x(s.kite[0]), y(s.kite[1]), 8, 0, 2 * Math.PI); g.fill();
  }
}

function connect() {
  const events = new EventSource('/events');
  events.addEventListener('open', () => {
    monitor.connected = true;
    $('connection').textContent = 'live';
    $('connection').classList.remove('lost');
  });
  events.addEventListener('error', () => {
    monitor.connected = false;
    const over = monitor.state && monitor.state.ended;
    $('connection').textContent = over ? 'run over: the harness stopped serving' : 'CONNECTION LOST, retrying';
    $('connection').classList.toggle('lost', !over);
  });
  events.addEventListener('setup', (e) => {
    monitor.setup = JSON.parse(e.data);
    $('system').textContent = `system ${monitor.setup.system}, kite ${monitor.setup.kite}`;
    $('token-row').hidden = !monitor.setup.token_required;
  });
  events.addEventListener('history', (e) => { monitor.track = JSON.parse(e.data); });
  events.addEventListener('message', (e) => {
    const s = JSON.parse(e.data);
    const last = monitor.track.length ? monitor.track[monitor.track.length - 1][0] : -Infinity;
    for (const p of s.track) if (p[0] > last) monitor.track.push(p);
    const keep = (monitor.setup ? monitor.setup.track_seconds : 10);
    const from = s.t - keep;
    let first = 0;
    while (first < monitor.track.length && monitor.track[first][0] < from) first++;
    if (first > 0) monitor.track.splice(0, first);
    monitor.state = s;
    monitor.updates++;
    showState(s);
    requestAnimationFrame(draw);
  });
}

async function control(action) {
  $('control-msg').textContent = `${action}: sending…`;
  try {
    const answer = await fetch(`/control/${action}`, {
      method: 'POST',
      headers: { 'X-Monitor-Token': tokenField.value },
      cache: 'no-store',
    });
    const body = await answer.json();
    $('control-msg').textContent = answer.ok
      ? `${action}: accepted, in force from the next step`
      : `${action} REFUSED: ${body.error}`;
  } catch (error) {
    $('control-msg').textContent = `${action} FAILED: ${error}`;
  }
}

$('neutral').addEventListener('click', () => control('neutral'));
$('resume').addEventListener('click', () => control('resume'));
window.addEventListener('resize', () => requestAnimationFrame(draw));
connect();
