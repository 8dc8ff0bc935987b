// Wiring: configuration, map, editor, plots, log-in, then telemetry and the mission actions.
import { api, download } from './api.js';
import { initAuth } from './auth.js';
import { initFarm } from './farm.js';
import { clearErrors, showError, showInfo } from './errors.js';
import { clearAssignments, showAssignments } from './collect.js';
import { initMap, showPath, replayTrack, vehicleColour } from './map.js';
import { editor, initEditor, missionBody, loadMission, mergeParsed, clearMission } from './mission.js';
import { addSample, initPlots, profilePlot, startPlotLoop } from './plots.js';
import { connectTelemetry, initSelection, telemetry } from './telemetry.js';

const $ = (id) => document.getElementById(id);
let progressTimer = null;
const ACTIVE = ['uploading', 'running', 'paused', 'returning', 'lost'];
let activeRun = null; // {id, sysids, state}: the mission being flown, watched live
// the preview on screen: its plan, the body it was planned for, the mission it became (Fly)
// and that mission's measured figures once flown
const shown = { plan: null, key: null, missionId: null, measured: null };

async function boot() {
  let config = { tile_url: '', tile_attribution: '' };
  try { config = await api('GET', '/config'); } catch (err) { showError('Cannot read the GCS configuration', err); }
  initMap(config);
  initSelection(); // the remembered vehicle before the editor draws its route
  initEditor();
  initFarm();
  initPlots();
  startPlotLoop(plotVehicle);
  telemetry.onVehicle(addSample);
  telemetry.onVehicle((v) => addPlotOption(v.sysid));
  initAuth(() => {
    connectTelemetry();
    refreshLists();
    watchLinks();
  });
  bindActions();
}

const busy = async (btn, fn) => {
  btn.disabled = true;
  try { return await fn(); } finally { btn.disabled = false; }
};

async function saveMission() {
  const body = missionBody();
  const m = editor.missionId
    ? await api('PUT', `/missions/${editor.missionId}`, body)
    : await api('POST', '/missions', body);
  editor.missionId = m.id;
  refreshLists();
  return m;
}

// Which vehicle the plots show: the operator's pick, else the vehicle of the mission in flight
// (the armed one first), else any armed vehicle, else the selected card.
function plotVehicle() {
  const pick = $('plot-vehicle').value;
  if (pick !== 'auto') return Number(pick);
  const armed = [...telemetry.vehicles.values()].filter((v) => v.armed).map((v) => v.sysid).sort((a, b) => a - b);
  const run = activeRun && ACTIVE.includes(activeRun.state) ? activeRun.sysids : [];
  const sysid = run.find((s) => armed.includes(s)) ?? run[0] ?? armed[0] ?? telemetry.selected;
  const auto = $('plot-vehicle').options[0];
  const text = sysid == null ? 'auto: the flying vehicle' : `auto: vehicle ${sysid}${armed.includes(sysid) ? ' (flying)' : ''}`;
  if (auto.textContent !== text) auto.textContent = text;
  return sysid;
}

function addPlotOption(sysid) {
  const sel = $('plot-vehicle');
  if (![...sel.options].some((o) => o.value === String(sysid))) sel.append(new Option(`vehicle ${sysid}`, String(sysid)));
}

const f = (x, d, unit) => (x == null || Number.isNaN(x) ? '–' : `${Number(x).toFixed(d)}${unit ? ` ${unit}` : ''}`);
const sumPhases = (v, k) => (v.phases || []).reduce((a, p) => a + p[k], 0);
const flightS = (v) => v.duration_s + sumPhases(v, 'duration_s'); // arming to touchdown

function renderStats(plan) {
  const el = $('plan-stats');
  el.hidden = false;
  const many = plan.vehicles.length > 1;
  const head = many ? `<div class="note" data-stat="totals">${plan.vehicles.length} vehicles:
    <b data-stat="energy">${f(plan.vehicles.reduce((a, v) => a + v.energy_wh, 0), 2, 'Wh')}</b> in all,
    <b data-stat="duration">${f(Math.max(...plan.vehicles.map(flightS)), 1, 's')}</b> the longest
    · separation ${f(plan.min_separation_m, 1, 'm')}</div>` : '';
  const measured = shown.measured || {};
  el.innerHTML = `${head}${plan.vehicles.map((v) => vehicleBlock(plan, v, measured[String(v.sysid)])).join('')}
    <div class="note">${plan.planner} · ${plan.status} · solved in ${f(plan.solve_time_s, 2, 's')}${plan.min_clearance_m != null ? ` · clearance ${f(plan.min_clearance_m, 1, 'm')}` : ''}.
    Energy and duration cover the whole flight, arming to touchdown. Through the companion this path is streamed as
    setpoints; the AUTO column is the same waypoints flown by the autopilot itself (estimated).</div>`;
  const width = el.clientWidth - 4;
  for (const v of plan.vehicles) profilePlot(el.querySelector(`[data-profile="${v.sysid}"]`), v.path, v.sysid, width);
}

function vehicleBlock(plan, v, m) {
  const s = v.sysid;
  const ratio = v.auto_energy_wh ? `${(v.energy_wh / v.auto_energy_wh).toFixed(2)}×` : '–';
  const mRatio = m && m.energy_wh != null ? ` · measured / planned ${(m.energy_wh / v.energy_wh).toFixed(2)}×` : '';
  const ground = sumPhases(v, 'energy_wh');
  const phases = (v.phases || []).map((p) => `${p.phase} ${f(p.energy_wh, 2, 'Wh')} · ${f(p.duration_s, 1, 's')}`).join('\n');
  return `<div class="vplan" data-vplan="${s}">
    <div class="vplan-head"><i class="sw" style="background:${vehicleColour(s)}"></i><b>vehicle ${s}</b>
      <span class="muted"><span data-stat="length-${s}">${f(v.length_m, 0, 'm')}</span> · mean ${f(v.mean_power_w, 0, 'W')}</span></div>
    <table class="cmp">
      <thead><tr><th></th><th>planned<br><small>${plan.planner}</small></th><th>AUTO<br><small>estimate</small></th><th>measured<br><small>battery</small></th></tr></thead>
      <tbody>
        <tr><th>energy</th><td data-stat="energy-${s}">${f(v.energy_wh, 2, 'Wh')}</td><td data-stat="auto-energy-${s}">${f(v.auto_energy_wh, 2, 'Wh')}</td><td data-stat="measured-energy-${s}">${f(m?.energy_wh, 2, 'Wh')}</td></tr>
        <tr><th>duration</th><td data-stat="duration-${s}">${f(flightS(v), 1, 's')}</td><td data-stat="auto-duration-${s}">${f(v.auto_duration_s, 1, 's')}</td><td data-stat="measured-duration-${s}">${f(m?.duration_s, 1, 's')}</td></tr>
        <tr><th>cruise</th><td data-stat="cruise-${s}">${f(v.cruise_speed_m_s, 1, 'm/s')}</td><td class="muted">≤ ${f(plan.v_max_m_s ?? null, 0, 'm/s')}</td><td></td></tr>
      </tbody>
    </table>
    <div class="ratio">planned / AUTO <b data-stat="ratio-${s}">${ratio}</b>${mRatio}</div>
    <div class="note" title="${phases}">trajectory ${f(v.path_energy_wh, 2, 'Wh')} · ${f(v.duration_s, 1, 's')}; take-off, finish and ground ${f(ground, 2, 'Wh')} · ${f(sumPhases(v, 'duration_s'), 1, 's')}</div>
    <div class="profile" data-profile="${s}"></div>
  </div>`;
}

async function runPreview(body) {
  const plan = await api('POST', `/plans?from_vehicle=${$('m-from-vehicle').checked}`, body);
  plan.v_max_m_s = body.limits.v_max_m_s;
  Object.assign(shown, { plan, key: JSON.stringify(body), missionId: null, measured: null });
  showPath(plan.vehicles, body.limits.v_max_m_s);
  if (body.kind === 'collect') showAssignments(plan, body.sensors); else clearAssignments();
  renderStats(plan);
  return plan;
}

function bindActions() {
  $('btn-preview').addEventListener('click', (e) => busy(e.target, async () => {
    try {
      await runPreview(missionBody());
      clearErrors('Preview failed');
    } catch (err) { showError('Preview failed', err); }
  }));
  $('btn-save').addEventListener('click', (e) => busy(e.target, async () => {
    try { const m = await saveMission(); showInfo('Mission saved', `#${m.id} ${m.name}`); } catch (err) { showError('Save failed', err); }
  }));
  $('btn-fly').addEventListener('click', (e) => busy(e.target, async () => {
    try {
      const body = missionBody();
      const m = await saveMission();
      const run = await api('POST', `/missions/${m.id}/start`, { via: 'auto' });
      showInfo('Mission started', `#${m.id} via ${run.via === 'mavlink' ? 'MAVLink (AUTO)' : run.via === 'companions' ? 'one companion per vehicle' : 'companion'}`);
      watchProgress(m.id, run.state);
      // planned next to measured: the preview of exactly this body, planned now if not on screen
      if (shown.key !== JSON.stringify(body)) await runPreview(body).catch(() => {});
      if (shown.key === JSON.stringify(body)) shown.missionId = m.id;
    } catch (err) { showError('Fly failed', err); }
  }));
  $('btn-clear').addEventListener('click', () => { clearMission(); clearAssignments(); $('plan-stats').hidden = true; shown.plan = shown.key = null; });
  for (const [id, action, label] of [['btn-pause', 'pause', 'Pause'], ['btn-resume', 'resume', 'Resume'],
    ['btn-abort', 'abort', 'Abort'], ['btn-home', 'return-home', 'Return home']]) {
    $(id).addEventListener('click', (e) => busy(e.target, async () => {
      if (!editor.missionId) { showError(`${label}: no mission`, 'save or fly a mission first'); return; }
      try { await api('POST', `/missions/${editor.missionId}/${action}`); showInfo(label, `mission #${editor.missionId}`); } catch (err) { showError(`${label} failed`, err); }
    }));
  }
  $('file-input').addEventListener('change', async (e) => {
    const f = e.target.files[0];
    e.target.value = '';
    if (!f) return;
    try {
      const parsed = await api('POST', '/files/parse', { filename: f.name, content: await f.text(), drop_unsupported: $('drop-unsupported').checked });
      mergeParsed(parsed);
      showInfo(`Imported ${f.name}`, [`${parsed.waypoints.length} waypoints, ${parsed.obstacles.length} obstacles`, ...parsed.warnings].join('\n'));
    } catch (err) { showError(`Cannot import ${f.name}`, err); }
  });
  document.querySelectorAll('[data-export]').forEach((b) => b.addEventListener('click', async () => {
    try {
      const m = await saveMission();
      const extra = b.dataset.export === 'kml' ? '&with_path=true' : '';
      await download(`/missions/${m.id}/export?format=${b.dataset.export}${extra}`, `mission.${b.dataset.export}`);
    } catch (err) { showError('Export failed', err); }
  }));
}

// The mission in flight, polled each second: its state and phase in the progress box and in the
// saved-missions list (live), and once it ends the measured energy next to the planned one.
function watchProgress(id, state = 'running') {
  clearInterval(progressTimer);
  activeRun = { id, sysids: [], state };
  const box = $('mission-progress');
  box.hidden = false;
  const tick = async () => {
    try {
      const p = await api('GET', `/missions/${id}/progress`);
      const changed = p.state !== activeRun.state;
      activeRun = { id, sysids: p.vehicles.map((x) => x.sysid), state: p.state };
      const v = p.vehicles[0] || {};
      const fr = p.vehicles.map((x) => x.fraction).filter((x) => x != null);
      const pct = fr.length ? Math.round((100 * fr.reduce((a, b) => a + b, 0)) / fr.length) : 0;
      const where = p.via !== 'mavlink' ? `${pct} %${p.message ? ` · ${p.message}` : ''}`
        : `item ${v.current_item ?? '–'} / ${v.items ? v.items - 1 : '–'}`;
      const meas = Object.entries(p.measured || {}).filter(([k, x]) => /^\d+$/.test(k) && x && x.energy_wh != null)
        .map(([k, x]) => `vehicle ${k}: <b data-k="measured-${k}">${f(x.energy_wh, 2, 'Wh')}</b> · ${f(x.duration_s, 1, 's')}`).join('<br>');
      box.innerHTML = `<b>Mission #${id}</b> · <span data-k="run-state">${p.state}</span> via ${p.via}
        · ${where}<div class="bar"><div style="width:${pct}%"></div></div>${meas ? `<div class="note">measured (whole flight, battery)<br>${meas}</div>` : ''}`;
      const li = document.querySelector(`#mission-list [data-mstate="${id}"]`);
      if (li) { li.textContent = p.state; li.classList.toggle('live', ACTIVE.includes(p.state)); }
      if (shown.plan && shown.missionId === id && JSON.stringify(p.measured || null) !== JSON.stringify(shown.measured)) {
        shown.measured = p.measured || null;
        renderStats(shown.plan);
      }
      const over = ['done', 'aborted', 'failed', 'idle', 'interrupted'].includes(p.state);
      if (over) clearInterval(progressTimer);
      if (changed || over) refreshLists();
    } catch (err) { clearInterval(progressTimer); activeRun = null; showError('Progress unavailable', err); }
  };
  tick();
  progressTimer = setInterval(tick, 1000);
}

function watchLinks() {
  const told = new Set();
  const tick = async () => {
    try {
      const h = await api('GET', '/health');
      const up = h.links.filter((l) => l.up).length;
      const pill = $('mavlink-status');
      pill.textContent = `MAVLink ${up}/${h.links.length} up`;
      pill.className = `pill ${up === h.links.length ? 'pill-on' : 'pill-off'}`;
      pill.title = h.links.map((l) => `${l.uri}: ${l.up ? 'up' : l.error || 'down'}`).join('\n');
      for (const l of h.links) {
        if (l.error && !told.has(l.error)) { told.add(l.error); showError(`MAVLink ${l.uri}`, l.error); }
      }
    } catch (err) { $('mavlink-status').className = 'pill pill-off'; }
  };
  tick();
  setInterval(tick, 5000);
}

async function refreshLists() {
  try {
    const missions = await api('GET', '/missions');
    const flying = missions.find((m) => ACTIVE.includes(m.state));
    if (flying && !activeRun) watchProgress(flying.id, flying.state); // e.g. after a reload
    $('mission-list').innerHTML = missions.slice(0, 20).map((m) => `<li data-mission="${m.id}"><span class="grow">#${m.id} ${m.name.replace(/</g, '&lt;')} <span class="mstate ${ACTIVE.includes(m.state) ? 'live' : ''}" data-mstate="${m.id}">${m.state}</span></span>
      <button class="btn btn-small" data-load="${m.id}">Load</button><button class="icon-btn" data-delm="${m.id}" title="delete">✕</button></li>`).join('') || '<li class="muted">none</li>';
    $('mission-list').querySelectorAll('[data-load]').forEach((b) => b.addEventListener('click', () => {
      const m = missions.find((x) => x.id === Number(b.dataset.load));
      loadMission(m.body, m.id);
    }));
    $('mission-list').querySelectorAll('[data-delm]').forEach((b) => b.addEventListener('click', async () => {
      try { await api('DELETE', `/missions/${b.dataset.delm}`); if (editor.missionId === Number(b.dataset.delm)) editor.missionId = null; refreshLists(); } catch (err) { showError('Delete failed', err); }
    }));
    const flights = await api('GET', '/flights');
    $('flight-list').innerHTML = flights.slice(0, 20).map((f) => `<li><span class="grow">#${f.id} vehicle ${f.sysid} · ${new Date(f.started_at + (f.started_at.endsWith('Z') || f.started_at.includes('+') ? '' : 'Z')).toLocaleTimeString()} · ${(f.bytes / 1024).toFixed(0)} kB</span>
      <button class="btn btn-small" data-replay="${f.id}">Replay</button><button class="btn btn-small" data-tlog="${f.id}">.tlog</button></li>`).join('') || '<li class="muted">none yet: a log starts when a vehicle arms</li>';
    $('flight-list').querySelectorAll('[data-tlog]').forEach((b) => b.addEventListener('click', () => download(`/flights/${b.dataset.tlog}/tlog`, 'flight.tlog').catch((err) => showError('Download failed', err))));
    $('flight-list').querySelectorAll('[data-replay]').forEach((b) => b.addEventListener('click', async () => {
      try { const t = await api('GET', `/flights/${b.dataset.replay}/track`); replayTrack(t.points, t.sysid); } catch (err) { showError('Replay failed', err); }
    }));
  } catch (err) { showError('Cannot list missions and flights', err); }
}

boot();
