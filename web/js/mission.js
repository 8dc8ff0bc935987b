// Mission editor: waypoints (click to add, drag to move, edit in the list, delete, reorder),
// obstacles (rectangles, circles), sensors with their radio range (thesis fig. 1.2).
import { L, getMap, clearPath, vehicleColour } from './map.js';

const $ = (id) => document.getElementById(id);
// one route per vehicle (sysid -> waypoints); the list and the markers edit the selected one
const state = { routes: new Map(), obstacles: [], sensors: [], tool: 'waypoint', pending: null, id: null,
  get current() { return Number($('m-vehicle').value) || 1; },
  get waypoints() {
    if (!this.routes.has(this.current)) this.routes.set(this.current, []);
    return this.routes.get(this.current);
  },
  set waypoints(v) { this.routes.set(this.current, v); } };
let wpLayer; let wpLine; let featureLayer; let otherLayer;
const changeHandlers = [];

export const editor = {
  get missionId() { return state.id; },
  set missionId(v) { state.id = v; },
  get waypoints() { return state.waypoints; },
  get sensors() { return state.sensors; },
  onChange(fn) { changeHandlers.push(fn); },
};

const num = (id) => Number($(id).value);
const defaultAlt = () => num('m-alt') || 10;

export function initEditor() {
  const map = getMap();
  wpLayer = L.layerGroup().addTo(map);
  featureLayer = L.layerGroup().addTo(map);
  otherLayer = L.layerGroup().addTo(map);
  wpLine = L.polyline([], { color: '#3b9eff', weight: 2, dashArray: '5 6', interactive: false }).addTo(map);
  $('m-vehicle').addEventListener('change', () => redraw());
  $('m-planner').addEventListener('change', plannerOptions);
  plannerOptions();
  document.querySelectorAll('#map-tools .tool').forEach((b) => b.addEventListener('click', () => setTool(b.dataset.tool)));
  map.on('click', (e) => onMapClick(e.latlng));
  $('wp-body').addEventListener('change', onTableEdit);
  $('wp-body').addEventListener('click', onTableButton);
  $('feature-list').addEventListener('click', (e) => {
    const b = e.target.closest('button[data-del]');
    if (!b) return;
    const [kind, i] = b.dataset.del.split(':');
    (kind === 'o' ? state.obstacles : state.sensors).splice(Number(i), 1);
    redraw();
  });
  redraw();
}

function setTool(tool) {
  state.tool = tool;
  state.pending = null;
  document.querySelectorAll('#map-tools .tool').forEach((b) => b.classList.toggle('active', b.dataset.tool === tool));
  getMap().getContainer().style.cursor = tool === 'none' ? '' : 'crosshair';
}

function onMapClick(ll) {
  const p = { lat: +ll.lat.toFixed(7), lon: +ll.lng.toFixed(7) };
  if (state.tool === 'waypoint') {
    state.waypoints.push({ ...p, alt_m: defaultAlt() });
  } else if (state.tool === 'sensor') {
    state.sensors.push({ name: `S${state.sensors.length + 1}`, ...p, range_m: num('sensor-range') || 50,
      data_kb: num('sensor-data') || 200, link_rate_kb_s: num('sensor-rate') || 20 });
  } else if (state.tool === 'rect' || state.tool === 'circle') {
    if (!state.pending) { state.pending = p; return; }
    const a = state.pending; state.pending = null;
    if (state.tool === 'rect') {
      const [s, n] = [Math.min(a.lat, p.lat), Math.max(a.lat, p.lat)];
      const [w, e] = [Math.min(a.lon, p.lon), Math.max(a.lon, p.lon)];
      state.obstacles.push({ kind: 'polygon', vertices: [{ lat: s, lon: w }, { lat: s, lon: e }, { lat: n, lon: e }, { lat: n, lon: w }] });
    } else {
      const r = getMap().distance([a.lat, a.lon], [p.lat, p.lon]);
      state.obstacles.push({ kind: 'circle', lat: a.lat, lon: a.lon, radius_m: Math.max(1, +r.toFixed(1)) });
    }
  } else return;
  redraw();
}

function wpIcon(i, sysid) {
  return L.divIcon({ className: '', html: `<div class="wp-icon" data-wp="${i}" data-owner="${sysid}" style="background:${vehicleColour(sysid)}">${i + 1}</div>`, iconSize: [22, 22], iconAnchor: [11, 11] });
}

// whose route this is: a label at its first waypoint, in the vehicle's colour
function routeLabel(sysid, w, current) {
  const html = `<div class="route-label${current ? ' current' : ''}" data-route="${sysid}" style="border-color:${vehicleColour(sysid)}">vehicle ${sysid}</div>`;
  return L.marker([w.lat, w.lon], { icon: L.divIcon({ className: '', html, iconSize: [70, 18], iconAnchor: [-14, 26] }), interactive: false, keyboard: false });
}

// the options each planner reads: the others are greyed out and left out of the body
const POLYNOMIAL = ['minvel', 'minacc', 'minjerk', 'minsnap'];
const uses = () => {
  const p = $('m-planner').value;
  return { corridor: p === 'minenergy' || POLYNOMIAL.includes(p), energy: p === 'minenergy', allocation: POLYNOMIAL.includes(p) };
};
function plannerOptions() {
  const u = uses();
  for (const [id, on] of [['m-corridor', u.corridor], ['m-wp-radius', u.energy], ['m-budget', u.energy], ['m-allocation', u.allocation]]) {
    $(id).disabled = !on;
    $(id).closest('label').classList.toggle('off', !on);
  }
  $('m-corridor').placeholder = u.energy ? '2 (default)' : 'none';
}

function redraw() {
  wpLayer.clearLayers();
  featureLayer.clearLayers();
  otherLayer.clearLayers();
  for (const [sysid, route] of state.routes) {
    if (sysid === state.current || !route.length) continue;
    const lls = route.map((w) => [w.lat, w.lon]);
    const c = vehicleColour(sysid);
    L.polyline(lls, { color: c, weight: 2, opacity: 0.6, dashArray: '3 5', interactive: false }).addTo(otherLayer);
    route.forEach((w, i) => L.circleMarker([w.lat, w.lon], { radius: 6, color: '#fff', weight: 1, fillColor: c, fillOpacity: 0.6, className: `route-${sysid}` })
      .bindTooltip(`vehicle ${sysid} · WP${i + 1}`).addTo(otherLayer));
    routeLabel(sysid, route[0], false).addTo(otherLayer);
  }
  if (state.waypoints.length) routeLabel(state.current, state.waypoints[0], true).addTo(wpLayer);
  wpLine.setStyle({ color: vehicleColour(state.current) });
  state.waypoints.forEach((w, i) => {
    const m = L.marker([w.lat, w.lon], { icon: wpIcon(i, state.current), draggable: true, title: `vehicle ${state.current} · waypoint ${i + 1}` }).addTo(wpLayer);
    m.on('dragend', () => {
      const ll = m.getLatLng();
      Object.assign(state.waypoints[i], { lat: +ll.lat.toFixed(7), lon: +ll.lng.toFixed(7) });
      redraw();
    });
  });
  wpLine.setLatLngs(state.waypoints.map((w) => [w.lat, w.lon]));
  state.obstacles.forEach((o) => {
    const style = { color: '#dc2626', weight: 2, fillColor: '#ef4444', fillOpacity: 0.25, className: 'obstacle' };
    if (o.kind === 'circle') L.circle([o.lat, o.lon], { radius: o.radius_m, ...style }).addTo(featureLayer);
    else L.polygon(o.vertices.map((v) => [v.lat, v.lon]), style).addTo(featureLayer);
  });
  state.sensors.forEach((s) => {
    L.circle([s.lat, s.lon], { radius: s.range_m, color: '#16a34a', weight: 1, dashArray: '4 4', fillColor: '#22c55e', fillOpacity: 0.12, interactive: false, className: 'sensor-range' }).addTo(featureLayer);
    L.circleMarker([s.lat, s.lon], { radius: 5, color: '#fff', weight: 2, fillColor: '#16a34a', fillOpacity: 1 })
      .bindTooltip(`${s.name} · ${s.range_m} m radio${s.data_kb ? ` · ${s.data_kb} kB at ${s.link_rate_kb_s} kB/s` : ''}`).addTo(featureLayer);
  });
  renderTable();
  renderFeatures();
  clearPath();
  changeHandlers.forEach((fn) => fn());
}

function renderTable() {
  $('wp-count').textContent = String(state.waypoints.length);
  const owner = $('wp-owner');
  owner.textContent = `vehicle ${state.current}`;
  owner.style.background = vehicleColour(state.current);
  owner.dataset.sysid = state.current;
  const rows = state.waypoints.map((w, i) => `<tr data-i="${i}">
    <td class="num">${i + 1}</td>
    <td><input data-f="lat" type="number" step="0.00001" value="${w.lat}" aria-label="latitude ${i + 1}"></td>
    <td><input data-f="lon" type="number" step="0.00001" value="${w.lon}" aria-label="longitude ${i + 1}"></td>
    <td><input data-f="alt_m" type="number" step="1" value="${w.alt_m}" aria-label="altitude ${i + 1}" style="width:52px"></td>
    <td class="act"><button class="icon-btn" data-a="up" title="move up">▲</button><button class="icon-btn" data-a="down" title="move down">▼</button><button class="icon-btn" data-a="del" title="delete">✕</button></td></tr>`);
  $('wp-body').innerHTML = rows.join('') || '<tr><td colspan="5" class="muted">Click the map to add waypoints.</td></tr>';
}

function renderFeatures() {
  const items = state.obstacles.map((o, i) => `<li><span><i class="sw sw-obst"></i>obstacle ${i + 1}: ${o.kind === 'circle' ? `circle r ${o.radius_m} m` : 'rectangle'}</span><button class="icon-btn" data-del="o:${i}" title="delete">✕</button></li>`)
    .concat(state.sensors.map((s, i) => `<li><span><i class="sw sw-sensor"></i>${s.name}: radio ${s.range_m} m${s.data_kb ? `, ${s.data_kb} kB` : ''}</span><button class="icon-btn" data-del="s:${i}" title="delete">✕</button></li>`));
  $('feature-list').innerHTML = items.join('') || '<li class="muted">Draw with Rectangle, Circle or Sensor.</li>';
}

function onTableEdit(e) {
  const tr = e.target.closest('tr[data-i]');
  if (!tr) return;
  const w = state.waypoints[Number(tr.dataset.i)];
  const v = Number(e.target.value);
  w[e.target.dataset.f] = e.target.value === '' ? NaN : v; // the server names the bad field
  redraw();
}

function onTableButton(e) {
  const b = e.target.closest('button[data-a]');
  if (!b) return;
  const i = Number(b.closest('tr').dataset.i);
  const w = state.waypoints;
  if (b.dataset.a === 'del') w.splice(i, 1);
  if (b.dataset.a === 'up' && i > 0) [w[i - 1], w[i]] = [w[i], w[i - 1]];
  if (b.dataset.a === 'down' && i + 1 < w.length) [w[i + 1], w[i]] = [w[i], w[i + 1]];
  redraw();
}

// an empty optional field is left out (the contract's default); anything typed is sent as it
// is, so the server names what it refuses (NaN and out-of-range included)
const optional = (id) => ($(id).disabled || $(id).value === '' ? undefined : Number($(id).value));

export function missionBody() {
  const body = {
    name: $('m-name').value || 'mission',
    kind: $('m-kind').value,
    planner: $('m-planner').value,
    limits: { v_max_m_s: num('m-vmax'), a_max_m_s2: num('m-amax') },
    safety_distance_m: num('m-safety'),
    clearance: $('m-clearance').value,
    altitude_m: num('m-alt'),
    finish: $('m-finish').value,
    setpoint_rate_hz: 10,
    vehicles: routesForBody(),
    obstacles: state.obstacles,
    sensors: state.sensors,
  };
  const opts = { corridor_m: optional('m-corridor'), waypoint_radius_m: optional('m-wp-radius'),
    time_budget_s: optional('m-budget'), wind_speed_m_s: optional('m-wind'), wind_from_deg: optional('m-wind-dir') };
  if (!$('m-allocation').disabled) opts.allocation = $('m-allocation').value;
  if (body.kind === 'collect') { // every known vehicle; a drawn first waypoint stands for its home
    opts.reserve_pct = optional('m-reserve');
    const drawn = new Map(body.vehicles.map((v) => [v.sysid, v.waypoints]));
    body.vehicles = [...$('m-vehicle').options].map((o) => Number(o.value))
      .map((sysid) => ({ sysid, waypoints: (drawn.get(sysid) || []).slice(0, 1) }));
  }
  for (const [k, v] of Object.entries(opts)) if (v !== undefined) body[k] = Number.isNaN(v) ? 'NaN' : v;
  return body;
}

function routesForBody() {
  const vs = [...state.routes].filter(([, r]) => r.length).sort(([a], [b]) => a - b)
    .map(([sysid, r]) => ({ sysid, waypoints: r.map((w) => ({ ...w })) }));
  return vs.length ? vs : [{ sysid: state.current, waypoints: [] }]; // the server names the gap
}

export function loadMission(body, id = null) {
  state.id = id;
  $('m-name').value = body.name;
  $('m-planner').value = body.planner;
  $('m-vmax').value = body.limits.v_max_m_s;
  $('m-amax').value = body.limits.a_max_m_s2;
  $('m-safety').value = body.safety_distance_m;
  $('m-clearance').value = body.clearance || 'continuous';
  $('m-alt').value = body.altitude_m;
  $('m-finish').value = body.finish;
  const put = (id, v) => { $(id).value = v ?? ''; };
  put('m-corridor', body.corridor_m);
  put('m-wp-radius', body.waypoint_radius_m ?? 1);
  put('m-budget', body.time_budget_s);
  put('m-wind', body.wind_speed_m_s || '');
  put('m-wind-dir', body.wind_from_deg || '');
  $('m-allocation').value = body.allocation || 'per_segment';
  $('m-kind').value = body.kind || 'waypoints';
  put('m-reserve', body.reserve_pct ?? 20);
  plannerOptions();
  state.routes = new Map(body.vehicles.map((v) => [v.sysid, v.waypoints.map((w) => ({ ...w }))]));
  body.vehicles.forEach((v) => ensureVehicleOption(v.sysid));
  $('m-vehicle').value = String(body.vehicles[0].sysid);
  state.obstacles = body.obstacles || [];
  state.sensors = body.sensors || [];
  redraw();
  const all = body.vehicles.flatMap((v) => v.waypoints.map((w) => [w.lat, w.lon]))
    .concat(state.sensors.map((s) => [s.lat, s.lon]));
  if (all.length) getMap().fitBounds(L.latLngBounds(all).pad(0.3));
}

export function mergeParsed(parsed) {
  state.waypoints.push(...parsed.waypoints);
  state.obstacles.push(...parsed.obstacles);
  if (parsed.altitude_m) $('m-alt').value = parsed.altitude_m;
  if (parsed.speed_m_s) $('m-vmax').value = parsed.speed_m_s;
  if (parsed.waypoints.length) $('m-finish').value = parsed.finish;
  redraw();
  const pts = parsed.waypoints.map((w) => [w.lat, w.lon]).concat(parsed.obstacles.flatMap((o) => (o.vertices || [o]).map((p) => [p.lat, p.lon])));
  if (pts.length) getMap().fitBounds(L.latLngBounds(pts).pad(0.3));
}

export function clearMission() {
  state.routes = new Map(); state.obstacles = []; state.sensors = []; state.id = null;
  redraw();
}

export function ensureVehicleOption(sysid) {
  const sel = $('m-vehicle');
  if (![...sel.options].some((o) => o.value === String(sysid))) {
    sel.append(new Option(String(sysid), String(sysid)));
  }
}
