// Live telemetry over the WebSocket: vehicle cards (HUD, mode and arming buttons, progress).
import { api, auth } from './api.js';
import { showError, showInfo } from './errors.js';
import { updateVehicle, vehicleColour } from './map.js';
import { ensureVehicleOption } from './mission.js';

const $ = (id) => document.getElementById(id);
const cards = new Map();
const listeners = [];
let selected = null;
let ws = null;

export const telemetry = {
  vehicles: new Map(),
  get selected() { return selected; },
  onVehicle(fn) { listeners.push(fn); },
};

const MODE_BUTTONS = [
  ['Attitude', 'STABILIZE'], ['Altitude', 'ALT_HOLD'], ['GPS hold', 'LOITER'],
  ['RTH', 'RTL'], ['Land', 'LAND'],
];
const FIX = ['no GPS', 'no fix', '2D', '3D', 'DGPS', 'RTK float', 'RTK fixed', 'static', 'PPP'];

// a vehicle that stops talking is marked LINK LOST and the operator is told, once
setInterval(() => {
  const now = performance.now();
  for (const v of telemetry.vehicles.values()) {
    if (!v.stale && now - v.received_at > STALE_MS) {
      v.stale = true;
      v.connected = false;
      renderCard(v);
      showError(`Vehicle ${v.sysid}: link lost`, `no telemetry for ${(STALE_MS / 1000).toFixed(0)} s`);
    }
  }
}, 1000);

export function connectTelemetry() {
  const proto = location.protocol === 'https:' ? 'wss' : 'ws';
  // the token rides in Sec-WebSocket-Protocol, never in the URL (URLs reach access logs)
  ws = new WebSocket(`${proto}://${location.host}/api/v1/ws/telemetry`, ['ecoswarm.telemetry', `bearer.${auth.token}`]);
  const pill = $('link-status');
  ws.onopen = () => { pill.textContent = 'telemetry live'; pill.className = 'pill pill-on'; };
  ws.onclose = (e) => {
    pill.textContent = 'telemetry offline'; pill.className = 'pill pill-off';
    if (e.code === 4401 || e.code === 4403) { showError('Telemetry refused', e.reason || 'log in again'); return; }
    setTimeout(connectTelemetry, 1500);
  };
  ws.onmessage = (e) => {
    const m = JSON.parse(e.data);
    for (const item of m.type === 'batch' ? m.items : [m]) {
      if (item.type === 'vehicle') onVehicle(item.vehicle);
      else if (item.type === 'rejected_sysid') onRejected(item);
    }
  };
}

// keyed-only signing: a sysid without a key is never a vehicle card, only this line
function onRejected(r) {
  const list = $('rejected-list');
  let el = list.querySelector(`[data-sysid="${Number(r.sysid)}"]`);
  if (!el) {
    el = document.createElement('div');
    el.className = 'rejected-sysid';
    el.dataset.sysid = Number(r.sysid);
    list.append(el);
  }
  const n = r.rejected || {};
  el.innerHTML = `<b>unknown sysid ${Number(r.sysid)} rejected</b> <small data-k="count">${Number(r.total)} frames`
    + ` (${Number(n.unsigned || 0)} unsigned, ${Number(n.unknown_key || 0)} signed with an unknown key)</small>`;
}

const alerted = new Map(); // sysid -> last alert id shown
const STALE_MS = 3000;

function onVehicle(v) {
  v.received_at = performance.now();
  const prev = telemetry.vehicles.get(v.sysid);
  if (prev && prev.stale) showInfo(`Vehicle ${v.sysid}`, 'telemetry back');
  if (v.alert_id && alerted.has(v.sysid) && v.alert_id !== alerted.get(v.sysid)) {
    showError(`Vehicle ${v.sysid} says`, v.alert);
  }
  alerted.set(v.sysid, v.alert_id);
  telemetry.vehicles.set(v.sysid, v);
  updateVehicle(v);
  renderCard(v);
  if (!prev) autoSelect();
  listeners.forEach((fn) => fn(v));
}

// Which vehicle the editor's clicks belong to is chosen deliberately, never "whichever was
// heard first": the one the operator last chose (kept in localStorage), else the lowest sysid
// heard. Until the operator chooses, a newly heard vehicle may move the choice, but never away
// from a route that already has waypoints.
const CHOICE_KEY = 'ecoswarm.vehicle';
const REMEMBERED_GRACE_MS = 3000;
let operatorChose = false;
let firstHeardAt = null;
let graceTimer = null;
let programmatic = false;

export function rememberedVehicle() {
  const n = Number(localStorage.getItem(CHOICE_KEY));
  return Number.isInteger(n) && n >= 1 && n <= 254 ? n : null;
}

function autoSelect() {
  if (operatorChose) return;
  const heard = [...telemetry.vehicles.keys()].sort((a, b) => a - b);
  const want = rememberedVehicle();
  if (firstHeardAt === null) firstHeardAt = performance.now();
  const waited = performance.now() - firstHeardAt;
  if (want !== null && !heard.includes(want) && waited < REMEMBERED_GRACE_MS) {
    clearTimeout(graceTimer); // give the remembered vehicle a moment to be heard
    graceTimer = setTimeout(autoSelect, REMEMBERED_GRACE_MS - waited + 10);
    return;
  }
  const target = heard.includes(want) ? want : heard[0];
  if (target === undefined || target === selected) return;
  if (selected !== null && editorHasRoute()) return;
  select(target);
}

const editorHasRoute = () => document.querySelectorAll('#wp-body tr[data-i]').length > 0;

export function chooseVehicle(sysid) { // the operator's choice: remembered across reloads
  operatorChose = true;
  localStorage.setItem(CHOICE_KEY, String(sysid));
  select(sysid);
}

function select(sysid) {
  selected = sysid;
  cards.forEach((el, id) => el.classList.toggle('selected', id === sysid));
  const sel = $('m-vehicle');
  ensureVehicleOption(sysid);
  if (sel.value !== String(sysid)) {
    sel.value = String(sysid);
    programmatic = true;
    try { sel.dispatchEvent(new Event('change')); } finally { programmatic = false; } // the editor shows this vehicle's route
  }
}

export function initSelection() {
  const want = rememberedVehicle();
  if (want !== null) { ensureVehicleOption(want); $('m-vehicle').value = String(want); }
  $('m-vehicle').addEventListener('change', () => {
    if (!programmatic) chooseVehicle(Number($('m-vehicle').value));
  });
}

const fmt = (x, d = 1) => {
  if (x == null || Number.isNaN(x)) return '–';
  const t = Number(x).toFixed(d);
  return /^-0(\.0+)?$/.test(t) ? t.slice(1) : t; // no "-0.0 m" on the ground
};

function buildCard(sysid) {
  $('no-vehicles')?.remove();
  ensureVehicleOption(sysid);
  const el = document.createElement('div');
  el.className = 'vcard';
  el.dataset.sysid = sysid;
  el.innerHTML = `
    <div class="vcard-head"><i class="sw" style="background:${vehicleColour(sysid)}"></i><span class="name">Vehicle ${sysid}</span>
      <span class="pill mode" data-k="mode">–</span><span class="pill" data-k="armed">–</span></div>
    <div class="hud">
      <div class="cell"><span>Altitude</span><b data-k="alt">–</b></div>
      <div class="cell"><span>Ground speed</span><b data-k="gs">–</b></div>
      <div class="cell" data-c="bat"><span>Battery</span><b data-k="bat">–</b></div>
      <div class="cell"><span>Energy used</span><b data-k="wh">–</b></div>
      <div class="cell" data-c="gps"><span>GPS</span><b data-k="gps">–</b></div>
      <div class="cell"><span>Power</span><b data-k="pw">–</b></div>
      <div class="cell" data-c="sig" style="grid-column: span 2"><span>MAVLink signing</span><b data-k="sig">–</b></div>
    </div>
    <div class="bar" title="mission progress"><div data-k="prog" style="width:0%"></div></div>
    <div class="vbtns">
      <button class="btn btn-danger" data-cmd="arm">Arm</button>
      <button class="btn" data-cmd="disarm">Disarm</button>
      <button class="btn" data-cmd="takeoff">Take off</button>
      ${MODE_BUTTONS.map(([label, mode]) => `<button class="btn" data-mode="${mode}">${label}</button>`).join('')}
    </div>
    <div class="vmsg" data-k="msg"></div>`;
  el.querySelector('.vcard-head').addEventListener('click', () => chooseVehicle(sysid));
  el.querySelectorAll('button[data-cmd]').forEach((b) => b.addEventListener('click', () => {
    const body = { kind: b.dataset.cmd };
    if (body.kind === 'takeoff') body.alt_m = Number($('m-alt').value) || 10;
    const v = telemetry.vehicles.get(sysid);
    if (body.kind === 'disarm' && v && v.landed_state !== 1
        && !window.confirm(`Vehicle ${sysid} may be in the air: disarming stops the motors. Disarm?`)) return;
    sendCommand(sysid, body, b.textContent);
  }));
  el.querySelectorAll('button[data-mode]').forEach((b) => b.addEventListener('click', () => sendCommand(sysid, { kind: 'mode', mode: b.dataset.mode }, b.textContent)));
  $('vehicle-list').append(el);
  cards.set(sysid, el);
  return el;
}

export async function sendCommand(sysid, body, label) {
  try {
    const r = await api('POST', `/vehicles/${sysid}/commands`, body);
    showInfo(`Vehicle ${sysid}: ${label}`, r.result.toLowerCase());
  } catch (err) {
    showError(`Vehicle ${sysid}: ${label} failed`, err);
  }
}

function renderCard(v) {
  const el = cards.get(v.sysid) || buildCard(v.sysid);
  const set = (k, html) => { const n = el.querySelector(`[data-k="${k}"]`); if (n.innerHTML !== html) n.innerHTML = html; };
  set('mode', v.connected ? v.mode : 'LINK LOST');
  const armed = el.querySelector('[data-k="armed"]');
  armed.textContent = v.armed ? 'ARMED' : 'DISARMED';
  armed.className = `pill ${v.armed ? 'armed' : 'disarmed'}`;
  set('alt', `${fmt(v.relative_alt_m)} <small>m</small>`);
  set('gs', `${fmt(v.ground_speed_m_s)} <small>m/s</small>`);
  set('bat', `${fmt(v.battery_v, 2)} <small>V</small> ${fmt(v.battery_pct, 0)}<small>%</small>`);
  set('wh', `${fmt(v.energy_used_wh, 2)} <small>Wh</small>`);
  set('gps', `${FIX[v.gps_fix] || v.gps_fix} <small>${v.gps_satellites ?? '–'} sat</small>`);
  set('pw', `${fmt(v.power_w, 0)} <small>W</small>`);
  el.querySelector('[data-c="bat"]').classList.toggle('bad', v.battery_pct != null && v.battery_pct < 25);
  el.querySelector('[data-c="gps"]').classList.toggle('bad', v.gps_fix < 3);
  el.querySelector('[data-c="gps"]').classList.toggle('good', v.gps_fix >= 3);
  const sg = v.signing || {};
  const rejected = Object.values(sg.rejected || {}).reduce((a, b) => a + b, 0);
  set('sig', sg.enabled ? `signed <small>key ${sg.fingerprint}${rejected ? ` · ${rejected} foreign frames rejected` : ''}</small>` : 'unsigned');
  el.querySelector('[data-c="sig"]').classList.toggle('good', !!sg.enabled);
  if (v.mission_count && v.mission_seq != null) {
    el.querySelector('[data-k="prog"]').style.width = `${Math.min(100, (100 * v.mission_seq) / Math.max(1, v.mission_count - 1))}%`;
  }
  el.querySelectorAll('button[data-mode]').forEach((b) => b.classList.toggle('active-mode', b.dataset.mode === v.mode));
  set('msg', (v.messages || []).slice(-1).map((t) => t.replace(/</g, '&lt;')).join(''));
  el.classList.toggle('stale', !v.connected);
}
