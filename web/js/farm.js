// The farm's collection on the map: each sensor's collected / pending volume on its range
// circle ("120/400 kB") and a progress bar of the whole collection. The vehicles report the
// sensors by their index in the SITL's farm file (NAMED_VALUE_FLOAT SD_i / SC_i / SV_i, see
// docs/sitl.md "Farm"); the mission's i-th sensor is labelled with report i. Vehicles of one
// SITL process report the same shared totals: per sensor the largest one counts.
import { L, getMap } from './map.js';
import { editor } from './mission.js';
import { telemetry } from './telemetry.js';

const $ = (id) => document.getElementById(id);
const RENDER_MS = 500; // at most two redraws a second, whatever the telemetry rate
const bySysid = new Map(); // sysid -> that vehicle's sensor reports
let layer = null;
let timer = null;
let drawn = '';

export function initFarm() {
  layer = L.layerGroup().addTo(getMap());
  telemetry.onVehicle((v) => {
    if (!v.sensors || !v.sensors.length) return;
    bySysid.set(v.sysid, v.sensors);
    schedule();
  });
  editor.onChange(() => { drawn = ''; schedule(); });
}

function schedule() {
  if (timer === null) timer = setTimeout(() => { timer = null; render(); }, RENDER_MS);
}

// per sensor index: {data_kb, collected_kb} over every vehicle's reports
export function farmProgress() {
  const rows = new Map();
  bySysid.forEach((sensors) => sensors.forEach((s) => {
    const r = rows.get(s.index) || { data_kb: null, collected_kb: 0 };
    if (s.data_kb != null) r.data_kb = s.data_kb;
    if (s.collected_kb != null) r.collected_kb = Math.max(r.collected_kb, s.collected_kb);
    rows.set(s.index, r);
  }));
  let data = 0; let got = 0; let complete = 0;
  rows.forEach((r) => {
    if (r.data_kb == null) return;
    r.collected_kb = Math.min(r.collected_kb, r.data_kb);
    data += r.data_kb; got += r.collected_kb;
    if (r.collected_kb >= r.data_kb * (1 - 1e-6)) complete += 1;
  });
  return { rows, data_kb: data, collected_kb: got, complete, known: [...rows.values()].filter((r) => r.data_kb != null).length };
}

const kb = (x) => (x >= 1000 ? `${(x / 1000).toFixed(1)} MB` : `${Math.round(x)} kB`);

function render() {
  const p = farmProgress();
  const key = JSON.stringify([...p.rows.entries()]);
  if (key === drawn) return;
  drawn = key;
  const box = $('farm-progress');
  box.hidden = p.known === 0;
  const frac = p.data_kb > 0 ? p.collected_kb / p.data_kb : 0;
  $('farm-bar').style.width = `${(100 * frac).toFixed(1)}%`;
  $('farm-text').textContent = `${p.complete}/${p.known} sensors · ${kb(p.collected_kb)} of ${kb(p.data_kb)} (${Math.round(100 * frac)} %)`;
  layer.clearLayers();
  editor.sensors.forEach((s, i) => {
    const r = p.rows.get(i);
    if (!r || r.data_kb == null) return;
    const f = r.collected_kb / r.data_kb;
    const done = f >= 1 - 1e-6;
    L.circle([s.lat, s.lon], { radius: s.range_m, weight: 2, color: done ? '#16a34a' : '#d97706', fillColor: done ? '#22c55e' : '#f59e0b', fillOpacity: 0.1 + 0.4 * f, interactive: false, className: 'sensor-collected' })
      .bindTooltip(`${Math.round(r.collected_kb)}/${Math.round(r.data_kb)} kB`, { permanent: true, direction: 'center', className: 'sensor-progress' })
      .addTo(layer);
  });
}
