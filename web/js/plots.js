// Altitude, ground speed and electrical power of one vehicle over time (uPlot), each plot titled
// with the vehicle it shows; the planned speed/power profile of a preview.
import uPlot from '/vendor/uplot/dist/uPlot.esm.js';

const WINDOW_S = 300;
const data = new Map(); // sysid -> [t[], alt[], speed[], power[]]
let plots = [];
let t0 = null;
let dirty = false;

const RANGES = { // keep small noise from filling the plot: a floor span per quantity
  'alt (m)': (u, lo, hi) => [Math.min(lo, 0), Math.max(hi, 5)],
  'speed (m/s)': (u, lo, hi) => [0, Math.max(hi, 1)],
  'power (W)': (u, lo, hi) => [0, Math.max(hi, 50)],
};

function opts(title, label, colour, el) {
  return {
    title, width: el.clientWidth - 12, height: el.clientHeight - 14,
    legend: { show: false },
    cursor: { drag: { x: false, y: false } },
    scales: { x: { time: false }, y: { range: RANGES[label] } },
    axes: [
      { stroke: '#8aa0b4', grid: { stroke: '#233140' }, ticks: { stroke: '#233140' }, label: '', size: 28 },
      { stroke: '#8aa0b4', grid: { stroke: '#233140' }, ticks: { stroke: '#233140' }, size: 54 },
    ],
    series: [{ label: 't (s)' }, { label, stroke: colour, width: 2, points: { show: false } }],
  };
}

const SPEC = [['plot-alt', 'Altitude (m) over time (s)', 'alt (m)', '#3b9eff'],
  ['plot-speed', 'Ground speed (m/s)', 'speed (m/s)', '#22c55e'],
  ['plot-power', 'Electrical power (W)', 'power (W)', '#f59e0b']];
let shown = null; // the sysid the plots show

export function initPlots() {
  const spec = SPEC;
  plots = spec.map(([id, title, label, colour]) => {
    const el = document.getElementById(id);
    return new uPlot(opts(title, label, colour, el), [[], []], el);
  });
  window.addEventListener('resize', () => plots.forEach((p, i) => {
    const el = document.getElementById(spec[i][0]);
    p.setSize({ width: el.clientWidth - 12, height: el.clientHeight - 14 });
  }));
}

export function addSample(v) {
  if (v.relative_alt_m == null) return;
  const now = v.server_time ?? Date.now() / 1000;
  if (t0 === null) t0 = now;
  let d = data.get(v.sysid);
  if (!d) { d = [[], [], [], []]; data.set(v.sysid, d); }
  const t = +(now - t0).toFixed(2);
  if (d[0].length && t <= d[0][d[0].length - 1]) return;
  d[0].push(t); d[1].push(v.relative_alt_m); d[2].push(v.ground_speed_m_s); d[3].push(v.power_w);
  while (d[0].length && d[0][0] < t - WINDOW_S) d.forEach((a) => a.shift());
  dirty = true;
}

function setTitles(sysid) {
  plots.forEach((p, i) => {
    const t = p.root.querySelector('.u-title');
    if (t) t.textContent = sysid == null ? SPEC[i][1] : `vehicle ${sysid} · ${SPEC[i][1]}`;
  });
  document.getElementById('plots').dataset.sysid = sysid ?? '';
}

// getSysid() names the vehicle to show (the operator's pick, else the flying one, else the
// selected card); the plots switch to it and say so in their titles
export function startPlotLoop(getSysid) {
  setInterval(() => {
    const sysid = getSysid();
    if (sysid !== shown) { shown = sysid; setTitles(sysid); dirty = true; }
    if (!dirty) return;
    dirty = false;
    const d = data.get(sysid) || [[], [], [], []];
    plots.forEach((p, i) => p.setData([d[0], d[i + 1]]));
  }, 500);
}

// the planned profile of one vehicle: speed (m/s, left axis) and power (W, right) against t
export function profilePlot(el, path, sysid, width) {
  el.innerHTML = '';
  const t = path.map((p) => p.t_s);
  const speed = path.map((p) => p.speed_m_s);
  const power = path.map((p) => (p.power_w == null ? null : p.power_w));
  const axis = { stroke: '#8aa0b4', grid: { stroke: '#233140' }, ticks: { stroke: '#233140' } };
  const u = new uPlot({
    title: `vehicle ${sysid} · planned speed and power`, width, height: 150,
    legend: { show: true, live: false },
    cursor: { drag: { x: false, y: false } },
    scales: { x: { time: false }, v: { range: (_, lo, hi) => [0, Math.max(hi, 1)] },
      w: { range: (_, lo, hi) => [Math.min(lo, 0), Math.max(hi, 50)] } },
    axes: [{ ...axis, size: 24 }, { ...axis, scale: 'v', size: 34 },
      { ...axis, scale: 'w', side: 1, size: 40, grid: { show: false } }],
    series: [{ label: 't (s)' }, { label: 'speed m/s', scale: 'v', stroke: '#22c55e', width: 2, points: { show: false } },
      { label: 'power W', scale: 'w', stroke: '#f59e0b', width: 2, points: { show: false } }],
  }, [t, speed, power], el);
  el.dataset.points = String(t.length);
  return u;
}
