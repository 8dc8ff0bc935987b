"""KML export: waypoints and the route (altitude relative to ground), obstacles, sensors with
their radio range, and the previewed path when given."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET

from gcs.missions.items import obstacle_ring

KML_NS = "http://www.opengis.net/kml/2.2"
# characters XML 1.0 cannot carry at all (ElementTree writes them and the file is then broken)
NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")


def _xml_text(text: str) -> str:
    """User text (mission and sensor names) as XML can hold it: control characters dropped."""
    return NOT_XML.sub("", text)


def _circle(lat: float, lon: float, r_m: float, n: int = 48) -> list[tuple[float, float]]:
    dlat = r_m / 111_320.0
    dlon = r_m / (111_320.0 * max(math.cos(math.radians(lat)), 1e-6))
    return [(lat + dlat * math.sin(2 * math.pi * k / n), lon + dlon * math.cos(2 * math.pi * k / n))
            for k in range(n + 1)]


def _alt(body: dict, w: dict) -> float:
    return w["alt_m"] if w.get("alt_m") is not None else body["altitude_m"]


def _placemark(doc: ET.Element, name: str, style: str) -> ET.Element:
    pm = ET.SubElement(doc, "Placemark")
    ET.SubElement(pm, "name").text = _xml_text(name)
    ET.SubElement(pm, "styleUrl").text = f"#{style}"
    return pm


def _polygon(pm: ET.Element, ring: list[tuple[float, float]]) -> None:
    poly = ET.SubElement(pm, "Polygon")
    outer = ET.SubElement(ET.SubElement(poly, "outerBoundaryIs"), "LinearRing")
    ET.SubElement(outer, "coordinates").text = " ".join(f"{lon:.8f},{lat:.8f},0"
                                                        for lat, lon in ring)


def export_kml(body: dict, paths: dict[int, list[dict]] | None = None, note: str = "") -> str:
    root = ET.Element("kml", xmlns=KML_NS)
    doc = ET.SubElement(root, "Document")
    ET.SubElement(doc, "name").text = _xml_text(body["name"])
    if note:
        ET.SubElement(doc, "description").text = _xml_text(note)
    for sid, colour in (("route", "ff2f7fff"), ("obstacle", "7f3030e0"), ("sensor", "4000a000"),
                        ("path", "ff00c8ff")):
        st = ET.SubElement(doc, "Style", id=sid)
        ET.SubElement(ET.SubElement(st, "LineStyle"), "color").text = colour
        ET.SubElement(ET.SubElement(st, "PolyStyle"), "color").text = colour
    for v in body["vehicles"]:
        folder = ET.SubElement(doc, "Folder")
        ET.SubElement(folder, "name").text = f"vehicle {v['sysid']}"
        for i, w in enumerate(v["waypoints"]):
            pt = ET.SubElement(_placemark(folder, f"WP{i + 1}", "route"), "Point")
            ET.SubElement(pt, "altitudeMode").text = "relativeToGround"
            ET.SubElement(pt, "coordinates").text = f"{w['lon']:.8f},{w['lat']:.8f},{_alt(body, w)}"
        line = ET.SubElement(_placemark(folder, "route", "route"), "LineString")
        ET.SubElement(line, "altitudeMode").text = "relativeToGround"
        ET.SubElement(line, "coordinates").text = " ".join(
            f"{w['lon']:.8f},{w['lat']:.8f},{_alt(body, w)}" for w in v["waypoints"])
        path = (paths or {}).get(v["sysid"])
        if path:
            line = ET.SubElement(_placemark(folder, "planned path", "path"), "LineString")
            ET.SubElement(line, "altitudeMode").text = "relativeToGround"
            ET.SubElement(line, "coordinates").text = " ".join(
                f"{p['lon']:.8f},{p['lat']:.8f},{p['alt_m']:.2f}" for p in path)
    for i, o in enumerate(body.get("obstacles", [])):
        if o["kind"] == "circle":
            ring = _circle(o["lat"], o["lon"], o["radius_m"])
        else:
            ring = obstacle_ring(o)
            ring.append(ring[0])
        _polygon(_placemark(doc, f"obstacle {i + 1}", "obstacle"), ring)
    for i, s in enumerate(body.get("sensors", [])):
        _polygon(_placemark(doc, s.get("name") or f"sensor {i + 1}", "sensor"),
                 _circle(s["lat"], s["lon"], s["range_m"]))
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode")
