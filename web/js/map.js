// The map: base tiles (configurable) with an offline grid fallback, vehicle markers with
// heading and trail, the planned path coloured by speed, replayed tracks.
import * as L from '/vendor/leaflet/dist/leaflet-src.esm.js';

export { L };
let map;
const vehicles = new Map(); // sysid -> {marker, trail, points}
let pathLayer = null;
let replayLayer = null;
const TRAIL_POINTS = 600;
const COLOURS = ['#7c3aed', '#0891b2', '#db2777', '#65a30d', '#475569', '#c2410c']; // apart from the speed ramp

export const vehicleColour = (sysid) => COLOURS[(Number(sysid) - 1 + COLOURS.length) % COLOURS.length];

const OfflineGrid = L.GridLayer.extend({
  createTile(coords) {
    const tile = document.createElement('canvas');
    const size = this.getTileSize();
    tile.width = size.x; tile.height = size.y;
    const ctx = tile.getContext('2d');
    ctx.fillStyle = '#e4e9ef';
    ctx.fillRect(0, 0, size.x, size.y);
    ctx.strokeStyle = '#c7d0da';
    ctx.lineWidth = 1;
    for (let i = 0; i <= 4; i++) {
      const p = (i * size.x) / 4 + 0.5;
      ctx.beginPath(); ctx.moveTo(p, 0); ctx.lineTo(p, size.y); ctx.stroke();
      ctx.beginPath(); ctx.moveTo(0, p); ctx.lineTo(size.x, p); ctx.stroke();
    }
    ctx.strokeStyle = '#9fb0c2';
    ctx.strokeRect(0.5, 0.5, size.x, size.y);
    const nw = this._map.unproject([coords.x * size.x, coords.y * size.y], coords.z);
    ctx.fillStyle = '#6b7d90';
    ctx.font = '10px system-ui, sans-serif';
    ctx.fillText(`${nw.lat.toFixed(5)}, ${nw.lng.toFixed(5)}`, 4, 12);
    return tile;
  },
});

export function initMap(config, centre = [44.418163, 26.086555]) {
  map = L.map('map', { zoomControl: true, maxZoom: 22 }).setView(centre, 18);
  const grid = new OfflineGrid({ maxZoom: 22, attribution: 'offline grid' });
  const setGrid = () => {
    if (!map.hasLayer(grid)) grid.addTo(map);
    document.getElementById('map').dataset.base = 'grid';
  };
  if (!config.tile_url) {
    setGrid();
  } else {
    const tiles = L.tileLayer(config.tile_url, { maxZoom: 22, maxNativeZoom: 19, attribution: config.tile_attribution });
    let loaded = 0; let failed = 0;
    tiles.on('tileload', () => { loaded++; document.getElementById('map').dataset.base = 'tiles'; });
    tiles.on('tileerror', () => { failed++; if (!loaded && failed >= 2) { map.removeLayer(tiles); setGrid(); } });
    tiles.addTo(map);
    setTimeout(() => { if (!loaded) { map.removeLayer(tiles); setGrid(); } }, 4000);
    L.control.layers({ 'Map tiles': tiles, 'Offline grid': grid }, {}, { position: 'topright' }).addTo(map);
  }
  L.control.scale({ imperial: false }).addTo(map);
  return map;
}

export const getMap = () => map;

function vehicleIcon(sysid, heading, armed) {
  const c = vehicleColour(sysid);
  const stroke = armed ? '#ffffff' : '#1f2937';
  const svg = `<svg width="34" height="34" viewBox="-17 -17 34 34" style="transform: rotate(${heading || 0}deg)">
    <path d="M0,-15 L10,11 L0,5 L-10,11 Z" fill="${c}" stroke="${stroke}" stroke-width="2" stroke-linejoin="round"/></svg>`;
  return L.divIcon({ className: 'veh-icon', html: svg, iconSize: [34, 34], iconAnchor: [17, 17] });
}

export function updateVehicle(v) {
  if (v.lat == null || v.lon == null || !map) return;
  let e = vehicles.get(v.sysid);
  const ll = [v.lat, v.lon];
  if (!e) {
    const c = vehicleColour(v.sysid);
    const marker = L.marker(ll, { icon: vehicleIcon(v.sysid, v.heading_deg, v.armed), zIndexOffset: 1000, interactive: true })
      .bindTooltip(`${v.sysid}`, { permanent: true, direction: 'right', offset: [12, 0], className: 'veh-label' })
      .addTo(map);
    marker.getElement()?.setAttribute('data-sysid', v.sysid);
    const trail = L.polyline([], { color: c, weight: 3, opacity: 0.85 }).addTo(map);
    e = { marker, trail, points: [], heading: null, armed: null };
    vehicles.set(v.sysid, e);
    if (vehicles.size === 1) map.setView(ll, map.getZoom());
  }
  e.marker.setLatLng(ll);
  const h = Math.round(v.heading_deg || 0);
  if (h !== e.heading || v.armed !== e.armed) {
    e.marker.setIcon(vehicleIcon(v.sysid, h, v.armed));
    e.marker.getElement()?.setAttribute('data-sysid', v.sysid);
    e.heading = h; e.armed = v.armed;
  }
  if (v.armed) {
    const last = e.points[e.points.length - 1];
    if (!last || Math.abs(last[0] - ll[0]) + Math.abs(last[1] - ll[1]) > 2e-7) {
      e.points.push(ll);
      if (e.points.length > TRAIL_POINTS) e.points.shift();
      e.trail.setLatLngs(e.points);
    }
  }
}

export function vehicleLatLng(sysid) {
  return vehicles.get(sysid)?.marker.getLatLng();
}

export function speedColour(speed, vmax) {
  const x = Math.max(0, Math.min(1, speed / Math.max(vmax, 1e-6)));
  const hue = 220 - 220 * x; // blue (slow) -> green -> yellow -> red (fast)
  return `hsl(${hue} 85% ${x > 0.3 && x < 0.7 ? 45 : 52}%)`;
}

export function showPath(vehiclesPlans, vmax) {
  clearPath();
  pathLayer = L.layerGroup().addTo(map);
  for (const vp of vehiclesPlans) {
    const pts = vp.path;
    for (let i = 0; i + 1 < pts.length; i += 2) {
      const j = Math.min(i + 2, pts.length - 1);
      L.polyline([[pts[i].lat, pts[i].lon], [pts[i + 1].lat, pts[i + 1].lon], [pts[j].lat, pts[j].lon]], {
        color: speedColour(pts[i + 1].speed_m_s, vmax), weight: 5, opacity: 0.95, interactive: false, className: 'plan-path',
      }).addTo(pathLayer);
    }
  }
  const legend = document.getElementById('speed-legend');
  legend.hidden = false;
  document.getElementById('legend-max').textContent = `${vmax} m/s`;
}

export function clearPath() {
  if (pathLayer) { map.removeLayer(pathLayer); pathLayer = null; }
  document.getElementById('speed-legend').hidden = true;
}

export function replayTrack(points, sysid) {
  if (replayLayer) map.removeLayer(replayLayer);
  replayLayer = L.layerGroup().addTo(map);
  const lls = points.filter((p) => p.lat != null).map((p) => [p.lat, p.lon]);
  if (!lls.length) return;
  L.polyline(lls, { color: '#f43f5e', weight: 3, dashArray: '6 5' }).addTo(replayLayer);
  const m = L.circleMarker(lls[0], { radius: 7, color: '#fff', fillColor: '#f43f5e', fillOpacity: 1 })
    .bindTooltip(`replay ${sysid}`).addTo(replayLayer);
  map.fitBounds(L.latLngBounds(lls).pad(0.2));
  let k = 0;
  const timer = setInterval(() => {
    k += Math.max(1, Math.floor(lls.length / 300));
    if (k >= lls.length) { clearInterval(timer); k = lls.length - 1; }
    m.setLatLng(lls[k]);
  }, 40);
}
