// Collect missions on the page: each vehicle's route and the sensors assigned to it in the
// vehicle's own colour, from the plan's visits (the collection's progress bar and each
// sensor's collected volume are farm.js's).
import { L, getMap, vehicleColour } from './map.js';

let layer = null;

export function clearAssignments() {
  if (layer) { getMap().removeLayer(layer); layer = null; }
}

// plan: PlanOut (vehicles[].path, vehicles[].visits); sensors: the mission body's, by index
export function showAssignments(plan, sensors) {
  clearAssignments();
  layer = L.layerGroup().addTo(getMap());
  for (const v of plan.vehicles) {
    const c = vehicleColour(v.sysid);
    L.polyline(v.path.map((p) => [p.lat, p.lon]), { color: c, weight: 2, opacity: 0.9, interactive: false, className: `collect-route route-${v.sysid}` }).addTo(layer);
    (v.visits || []).forEach((x, k) => {
      const s = sensors[x.index];
      if (s) L.polyline([[s.lat, s.lon], [x.lat, x.lon]], { color: c, weight: 1, dashArray: '2 3', interactive: false }).addTo(layer);
      L.circleMarker([x.lat, x.lon], { radius: 4, color: '#fff', weight: 1, fillColor: c, fillOpacity: 1, className: `collect-visit visit-${v.sysid}` })
        .bindTooltip(`${x.sensor} → vehicle ${v.sysid} (#${k + 1}) · ${x.dwell_s > 0 ? `dwell ${x.dwell_s.toFixed(1)} s` : 'pass'} · ${x.expected_kb.toFixed(0)} kB`).addTo(layer);
    });
  }
}
