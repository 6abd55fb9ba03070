"""One entry point for field files: :func:`read_field` picks the reader by the file's suffix.

``.geojson`` / ``.json``: :func:`~rsac_rl.fields.geojson.read_geojson`; ``.yaml`` / ``.yml``:
:func:`~rsac_rl.fields.yaml_fields.read_yaml_field`; ``.shp`` / ``.gpkg`` / ``.fgb``: read with the optional
``pyogrio`` package (``pip install pyogrio``), its features then go through the GeoJSON rules (the
``role``, ``radius`` and ``width`` attributes, the layer's CRS as the coordinates' CRS).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rsac_rl.fields.geojson import field_from_geojson, read_geojson
from rsac_rl.fields.model import Field
from rsac_rl.fields.validate import fail
from rsac_rl.fields.yaml_fields import read_yaml_field

__all__ = ["OGR_SUFFIXES", "read_field"]

OGR_SUFFIXES = (".shp", ".gpkg", ".fgb")


def read_field(path: str | Path, local_crs: str | int | None = None) -> Field:
    """The field stored in ``path`` (GeoJSON, YAML layout, or through pyogrio a shapefile / GeoPackage).

    Args:
        path: the file; local_crs: the projected CRS to work in for map files (default: UTM of the centroid).

    Raises:
        FieldError: one line naming the file and the problem (also for a missing file, an unknown suffix or
            a missing optional reader).
    """
    p = Path(path)
    if not p.is_file():
        raise fail(str(p), "no such file")
    suffix = p.suffix.lower()
    if suffix in (".geojson", ".json"):
        return read_geojson(p, local_crs)
    if suffix in (".yaml", ".yml"):
        return read_yaml_field(p)
    if suffix in OGR_SUFFIXES:
        return _read_ogr(p, local_crs)
    raise fail(
        str(p), f"unknown field file type {suffix!r} (use .geojson, .json, .yaml, .yml or {', '.join(OGR_SUFFIXES)})"
    )


def _read_ogr(path: Path, local_crs: str | int | None) -> Field:
    """A shapefile / GeoPackage layer as GeoJSON features (needs pyogrio)."""
    try:
        import pyogrio
    except ImportError:
        raise fail(
            str(path), f"reading {path.suffix} files needs the optional package pyogrio (pip install pyogrio)"
        ) from None
    import shapely

    try:
        meta, _, wkb, values = pyogrio.raw.read(path)
    except Exception as e:  # pyogrio raises its own DataSourceError / DataLayerError
        raise fail(
            str(path), f"cannot read the layer: {str(e).splitlines()[0] if str(e) else type(e).__name__}"
        ) from None
    names = list(meta.get("fields", []))
    feats: list[dict[str, Any]] = []
    for i, geom in enumerate(shapely.from_wkb(wkb)):
        props = {n: _plain(values[k][i]) for k, n in enumerate(names)}
        feats.append({"type": "Feature", "properties": props, "geometry": json.loads(shapely.to_geojson(geom))})
    data: dict[str, Any] = {"type": "FeatureCollection", "features": feats}
    if meta.get("crs"):
        data["crs"] = str(meta["crs"])
    return field_from_geojson(data, str(path), local_crs)


def _plain(v: Any) -> Any:
    """A numpy scalar as a plain Python value (so the GeoJSON rules' type checks apply)."""
    return v.item() if hasattr(v, "item") else v
