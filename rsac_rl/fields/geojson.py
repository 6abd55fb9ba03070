"""Read a field from GeoJSON (RFC 7946, lon/lat) into local metres.

Which feature is what (``properties.role``):

* ``role: boundary``: the field (one Polygon, or a MultiPolygon of one part). Its holes become obstacles.
  Without one, the largest polygon is the field and the other polygons without a role are obstacles.
* ``role: obstacle``: a Polygon or MultiPolygon (holes of an obstacle are filled: nothing inside it is
  reachable), a Point with ``radius`` (metres: a tree, a pole), or a LineString / MultiLineString with
  ``width`` (metres: a fence, a ditch; flat ends, so a gap between two lines is a gate of that size).
* any other role is an error; so is a file with no polygon.

Coordinates: RFC 7946 positions are lon/lat (a third value, altitude, is dropped). A GeoJSON-2008 ``crs``
member (``{"type": "name", "properties": {"name": "EPSG:32631"}}``, or a plain string / EPSG number)
names the CRS the coordinates are in instead; a projected one must be in metres. Lon/lat is projected to
the UTM zone of the field's centroid (the regular 6-degree zones; Norway's and Svalbard's exceptions are
not applied: still a valid conformal frame), or to the projected CRS named by a foreign member
``local_crs`` or the ``local_crs`` argument. The local origin is the lower-left corner of the projected
boundary's bounding box.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from rsac_rl.fields.model import Field
from rsac_rl.fields.validate import FieldError, clean_ring, fail

__all__ = ["field_from_geojson", "path_feature", "read_geojson", "utm_crs"]

ROLES = ("boundary", "obstacle")


def read_geojson(path: str | Path, local_crs: str | int | None = None) -> Field:
    """The field of a GeoJSON file, in local metres (see the module docstring).

    Args:
        path: a ``.geojson`` / ``.json`` file.
        local_crs: the projected CRS to work in (default: the file's ``local_crs`` member, else UTM).

    Raises:
        FieldError: one line naming the file: unreadable or invalid JSON, an unknown role, no polygon, an
            unclosed or self-intersecting ring, a CRS that cannot be read, an obstacle outside the field.
    """
    p = Path(path)
    src = str(p)
    try:
        text = p.read_text()
    except OSError as e:
        raise fail(src, f"cannot read the file ({e.strerror or e})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise fail(src, f"invalid JSON at line {e.lineno} column {e.colno}: {e.msg}") from None
    return field_from_geojson(data, src, local_crs)


def _crs(value: Any, what: str, source: str):  # noqa: ANN202 (pyproj.CRS)
    """A pyproj CRS from a GeoJSON-2008 ``crs`` member, a string or an EPSG number."""
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    if isinstance(value, Mapping):
        value = (value.get("properties") or {}).get("name", value.get("name"))
    if isinstance(value, bool) or not isinstance(value, str | int):
        raise fail(source, f"cannot read the {what} {value!r} (give a name such as 'EPSG:32631')")
    try:
        return CRS.from_user_input(value)
    except CRSError as e:
        raise fail(source, f"cannot read the {what} {value!r}: {str(e).splitlines()[0]}") from None


def utm_crs(lon: float, lat: float) -> str:
    """``"EPSG:326zz"`` (north) or ``"EPSG:327zz"`` (south): the regular UTM zone of ``(lon, lat)``."""
    zone = int(math.floor((lon + 180.0) / 6.0)) % 60 + 1
    return f"EPSG:{(32600 if lat >= 0 else 32700) + zone}"


def _features(data: Any, source: str) -> list[Mapping[str, Any]]:
    """The features of a FeatureCollection, a Feature or a bare geometry."""
    if not isinstance(data, Mapping):
        raise fail(source, "a GeoJSON file must hold an object (FeatureCollection, Feature or geometry)")
    kind = data.get("type")
    if kind == "FeatureCollection":
        feats = data.get("features")
        if not isinstance(feats, list):
            raise fail(source, "FeatureCollection without a 'features' list")
        return feats
    if kind == "Feature":
        return [data]
    if kind in ("Polygon", "MultiPolygon"):
        return [{"type": "Feature", "properties": {}, "geometry": data}]
    raise fail(source, f"unsupported GeoJSON type {kind!r} (need FeatureCollection, Feature, Polygon or MultiPolygon)")


def _polygons(geom: Mapping[str, Any], what: str, source: str) -> list[list[list[Sequence[float]]]]:
    """Polygon / MultiPolygon coordinates as a list of polygons, each a list of rings (unvalidated)."""
    coords = geom.get("coordinates")
    if not isinstance(coords, list) or not coords:
        raise fail(source, f"{what}: {geom.get('type')} without coordinates")
    polys = [coords] if geom["type"] == "Polygon" else coords
    if not all(isinstance(p, list) and p and all(isinstance(r, list) for r in p) for p in polys):
        raise fail(source, f"{what}: malformed {geom['type']} coordinates")
    return polys


def _number(props: Mapping[str, Any], key: str, what: str, source: str) -> float:
    """A positive finite number property (metres)."""
    v = props.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise fail(source, f"{what} needs a '{key}' property > 0 in metres, got {v!r}")
    return float(v)


def _parse(feats: list[Any], source: str) -> dict[str, list]:
    """Sort the features into boundary candidates and obstacles (still in source coordinates)."""
    out: dict[str, list] = {"boundary": [], "unroled": [], "polygons": [], "points": [], "lines": []}
    for i, f in enumerate(feats):
        what = f"feature {i}"
        if not isinstance(f, Mapping) or f.get("type") != "Feature":
            raise fail(source, f"{what} is not a GeoJSON Feature")
        props = f.get("properties") or {}
        if not isinstance(props, Mapping):
            raise fail(source, f"{what}: 'properties' must be an object")
        role = props.get("role")
        if role is not None and role not in ROLES:
            raise fail(source, f"{what}: unknown role {role!r} (use 'boundary' or 'obstacle')")
        geom = f.get("geometry")
        if not isinstance(geom, Mapping):
            raise fail(source, f"{what} has no geometry")
        kind = geom.get("type")
        what = f"{what} ({kind}{', role ' + role if role else ''})"
        if kind in ("Polygon", "MultiPolygon"):
            polys = _polygons(geom, what, source)
            if role == "boundary":
                out["boundary"].append((what, polys))
            else:
                out["polygons" if role == "obstacle" else "unroled"].extend((what, p) for p in polys)
        elif kind == "Point" and role != "boundary":
            out["points"].append((what, geom.get("coordinates"), _number(props, "radius", what, source)))
        elif kind in ("LineString", "MultiLineString") and role != "boundary":
            lines = [geom.get("coordinates")] if kind == "LineString" else geom.get("coordinates") or []
            out["lines"].extend((what, ln, _number(props, "width", what, source)) for ln in lines)
        else:
            raise fail(source, f"{what}: unsupported geometry for this role (a field is a Polygon)")
    return out


def _pick_boundary(parts: dict[str, list], source: str) -> tuple[str, list]:
    """The boundary polygon (``role: boundary``, else the largest polygon without a role)."""
    if len(parts["boundary"]) > 1:
        raise fail(source, f"{len(parts['boundary'])} features have role 'boundary'; a file holds one field")
    if parts["boundary"]:
        what, polys = parts["boundary"][0]
        if len(polys) != 1:
            raise fail(source, f"{what} is a MultiPolygon of {len(polys)} parts; the field must be one polygon")
        return what, polys[0]
    if not parts["unroled"]:
        raise fail(source, "no polygon in the file (the field must be a Polygon feature, e.g. with role 'boundary')")

    def area(item: tuple[str, list]) -> float:
        try:
            return abs(shapely.Polygon([tuple(p[:2]) for p in item[1][0]]).area)
        except (TypeError, ValueError, IndexError):
            return -1.0

    best = max(range(len(parts["unroled"])), key=lambda i: area(parts["unroled"][i]))
    what, poly = parts["unroled"].pop(best)
    parts["polygons"].extend(parts["unroled"])
    parts["unroled"] = []
    return what, poly


def _frames(data: Mapping[str, Any], ring: list, source: str, local_crs: Any):  # noqa: ANN202
    """(source CRS, local projected CRS, transformer) for the file."""
    from pyproj import CRS, Transformer

    src_crs = _crs(data["crs"], "CRS", source) if "crs" in data else CRS.from_user_input("OGC:CRS84")
    if local_crs is None and "local_crs" in data:
        local_crs = data["local_crs"]
    if local_crs is not None:
        dst = _crs(local_crs, "local CRS", source)
    elif src_crs.is_projected:
        dst = src_crs
    else:
        pts = np.asarray([p[:2] for p in ring], dtype=np.float64)
        if src_crs.is_geographic and not ((np.abs(pts[:, 0]) <= 180).all() and (np.abs(pts[:, 1]) <= 90).all()):
            raise fail(source, "coordinates are not lon/lat degrees; name their CRS with a 'crs' member")
        lon, lat = shapely.Polygon(pts).centroid.coords[0]
        if abs(lat) > 84:
            raise fail(source, f"the field's latitude {lat:.3f} is outside UTM's range; give a local_crs")
        dst = CRS.from_user_input(utm_crs(lon, lat))
    if not dst.is_projected:
        raise fail(source, f"the local CRS {dst.to_string()!r} is not projected (need metres)")
    units = {a.unit_name for a in dst.axis_info}
    if not units <= {"metre", "meter"}:
        raise fail(source, f"the local CRS {dst.to_string()!r} is in {', '.join(sorted(units))}, not metres")
    return dst, Transformer.from_crs(src_crs, dst, always_xy=True)


def _project(tr: Any, ring: Sequence[Sequence[float]], what: str, source: str, closed: bool = True) -> np.ndarray:
    """``[N, 2]`` projected coordinates of a ring or line (validated as numbers; rings must be closed)."""
    if closed:
        ring = clean_ring(ring, what, source, require_closed=True)  # numbers, closure, simple, in source degrees
    try:
        pts = np.asarray([(float(p[0]), float(p[1])) for p in ring], dtype=np.float64).reshape(-1, 2)
    except (TypeError, ValueError, IndexError):
        raise fail(source, f"{what}: positions must be [x, y] numbers") from None
    x, y = tr.transform(pts[:, 0], pts[:, 1])
    out = np.stack([np.asarray(x), np.asarray(y)], -1)
    if not np.isfinite(out).all():
        raise fail(source, f"{what}: coordinates cannot be projected (outside the CRS's area?)")
    return out


def field_from_geojson(data: Any, source: str = "<geojson>", local_crs: str | int | None = None) -> Field:
    """The field of a parsed GeoJSON object (see :func:`read_geojson`; ``source`` names it in errors)."""
    parts = _parse(_features(data, source), source)
    what, bpoly = _pick_boundary(parts, source)
    dst, tr = _frames(data, bpoly[0], source, local_crs)
    outer = _project(tr, bpoly[0], f"{what} outer ring", source)
    origin = outer.min(0)
    loc = lambda a: [tuple(v) for v in (a - origin)]  # noqa: E731
    polygons = [loc(_project(tr, r, f"{what} hole {k}", source)) for k, r in enumerate(bpoly[1:])]
    for what_o, poly in parts["polygons"]:
        polygons.append(loc(_project(tr, poly[0], f"{what_o} outer ring", source)))
    discs = []
    for what_p, xy, radius in parts["points"]:
        if not isinstance(xy, list) or len(xy) < 2:
            raise fail(source, f"{what_p}: a Point needs [lon, lat] coordinates")
        c = _project(tr, [xy], what_p, source, closed=False)[0] - origin
        discs.append((float(c[0]), float(c[1]), radius))
    for what_l, line, width in parts["lines"]:
        if not isinstance(line, list) or len(line) < 2:
            raise fail(source, f"{what_l}: a line needs at least 2 positions")
        xy = _project(tr, line, what_l, source, closed=False) - origin
        band = shapely.LineString(xy).buffer(width / 2, cap_style="flat", join_style="mitre", mitre_limit=2.0)
        polygons.extend(list(g.exterior.coords)[:-1] for g in getattr(band, "geoms", [band]))
    try:
        return Field(
            tuple(loc(outer)),
            polygons=tuple(tuple(p) for p in polygons),
            discs=tuple(discs),
            name=source,
            crs=dst.to_string(),
            origin=(float(origin[0]), float(origin[1])),
            contain_body=True,
        )
    except FieldError:
        raise
    except ValueError as e:  # pragma: no cover - defensive: any other geometry error, still one line
        raise fail(source, str(e)) from None


def path_feature(field: Field, path: np.ndarray, properties: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """A GeoJSON Feature holding a local ``[P, 2]`` path as a lon/lat LineString (RFC 7946 order lon, lat)."""
    lonlat = field.to_lonlat(np.asarray(path, dtype=np.float64).reshape(-1, 2))
    return {
        "type": "Feature",
        "properties": dict(properties or {}),
        "geometry": {"type": "LineString", "coordinates": [[float(a), float(b)] for a, b in lonlat]},
    }
