// Wiring: configuration, map, editor, plots, log-in, then telemetry and the mission actions.
import { api, download } from './api.js';
import { initAuth } from './auth.js';
import { clearErrors, showError, showInfo } from './errors.js';
import { initMap, showPath, replayTrack } from './map.js';
import { editor, initEditor, missionBody, loadMission, mergeParsed, clearMission } from './mission.js';
import { addSample, initPlots, startPlotLoop } from './plots.js';
import { connectTelemetry, telemetry } from './telemetry.js';

const $ = (id) => document.getElementById(id);
let progressTimer = null;

async function boot() {
  let config = { tile_url: '', tile_attribution: '' };
  try { config = await api('GET', '/config'); } catch (err) { showError('Cannot read the GCS configuration', err); }
  initMap(config);
  initEditor();
  initPlots();
  startPlotLoop(() => telemetry.selected);
  telemetry.onVehicle(addSample);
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

function renderStats(plan) {
  const sum = (k) => plan.vehicles.reduce((a, v) => a + v[k], 0);
  const v = { length_m: sum('length_m'), energy_wh: sum('energy_wh'),
    duration_s: Math.max(...plan.vehicles.map((x) => x.duration_s)),
    mean_power_w: sum('mean_power_w') / plan.vehicles.length };
  const per = plan.vehicles.length > 1 ? plan.vehicles.map((x) => `vehicle ${x.sysid}: ${x.length_m.toFixed(0)} m · ${x.duration_s.toFixed(0)} s · ${x.energy_wh.toFixed(2)} Wh`).join('<br>') : '';
  const el = $('plan-stats');
  el.hidden = false;
  el.innerHTML = `${per ? `<div class="note">${plan.vehicles.length} vehicles (totals; duration of the slowest)<br>${per}</div>` : ''}
    <div class="stat"><b data-stat="length">${v.length_m.toFixed(1)} m</b><span>path length</span></div>
    <div class="stat"><b data-stat="duration">${v.duration_s.toFixed(1)} s</b><span>duration</span></div>
    <div class="stat"><b data-stat="energy">${v.energy_wh.toFixed(2)} Wh</b><span>energy</span></div>
    <div class="stat"><b data-stat="power">${v.mean_power_w.toFixed(0)} W</b><span>mean power</span></div>
    <div class="note">${plan.planner} · solved in ${plan.solve_time_s.toFixed(2)} s. Flown through the companion this path is
    streamed as setpoints; as a plain MAVLink (AUTO) mission the autopilot flies straight legs between the waypoints.</div>`;
}

function bindActions() {
  $('btn-preview').addEventListener('click', (e) => busy(e.target, async () => {
    try {
      const body = missionBody();
      const plan = await api('POST', `/plans?from_vehicle=${$('m-from-vehicle').checked}`, body);
      showPath(plan.vehicles, body.limits.v_max_m_s);
      renderStats(plan);
      clearErrors('Preview failed');
    } catch (err) { showError('Preview failed', err); }
  }));
  $('btn-save').addEventListener('click', (e) => busy(e.target, async () => {
    try { const m = await saveMission(); showInfo('Mission saved', `#${m.id} ${m.name}`); } catch (err) { showError('Save failed', err); }
  }));
  $('btn-fly').addEventListener('click', (e) => busy(e.target, async () => {
    try {
      const m = await saveMission();
      const run = await api('POST', `/missions/${m.id}/start`, { via: 'auto' });
      showInfo('Mission started', `#${m.id} via ${run.via === 'mavlink' ? 'MAVLink (AUTO)' : 'companion'}`);
      watchProgress(m.id);
    } catch (err) { showError('Fly failed', err); }
  }));
  $('btn-clear').addEventListener('click', () => { clearMission(); $('plan-stats').hidden = true; });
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

function watchProgress(id) {
  clearInterval(progressTimer);
  const box = $('mission-progress');
  box.hidden = false;
  const tick = async () => {
    try {
      const p = await api('GET', `/missions/${id}/progress`);
      const v = p.vehicles[0] || {};
      const fr = p.vehicles.map((x) => x.fraction).filter((x) => x != null);
      const pct = fr.length ? Math.round((100 * fr.reduce((a, b) => a + b, 0)) / fr.length) : 0;
      const where = p.via === 'companion' ? `${pct} %${p.message ? ` · ${p.message}` : ''}`
        : `item ${v.current_item ?? '–'} / ${v.items ? v.items - 1 : '–'}`;
      box.innerHTML = `<b>Mission #${id}</b> · <span data-k="run-state">${p.state}</span> via ${p.via}
        · ${where}<div class="bar"><div style="width:${pct}%"></div></div>`;
      if (['done', 'aborted', 'failed'].includes(p.state)) { clearInterval(progressTimer); refreshLists(); }
    } catch (err) { clearInterval(progressTimer); showError('Progress unavailable', err); }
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
    $('mission-list').innerHTML = missions.slice(0, 20).map((m) => `<li><span class="grow">#${m.id} ${m.name.replace(/</g, '&lt;')} <span class="muted">${m.state}</span></span>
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
