"""Real fields: a boundary polygon with polygon, circle and rectangle obstacles, in metres.

:class:`Field` (:mod:`~rsac_rl.fields.model`) is the geometry; :func:`read_field` reads it from GeoJSON
(lon/lat, projected to UTM), a YAML layout, or (with pyogrio) a shapefile / GeoPackage; bad input raises
:class:`FieldError` (:mod:`~rsac_rl.fields.validate`), a one-line :class:`~rsac_rl.configs.ConfigError`.
The exact planner on fields is :mod:`rsac_rl.planning.polygon_planner`.
"""

from __future__ import annotations

from rsac_rl.fields.geojson import field_from_geojson, path_feature, read_geojson
from rsac_rl.fields.io import read_field
from rsac_rl.fields.model import CIRCLE_SIDES, MITRE_LIMIT, Field, circle_polygon
from rsac_rl.fields.validate import FieldError, check_point, check_reachable
from rsac_rl.fields.yaml_fields import field_from_layout, read_yaml_field

__all__ = [
    "CIRCLE_SIDES",
    "MITRE_LIMIT",
    "Field",
    "FieldError",
    "check_point",
    "check_reachable",
    "circle_polygon",
    "field_from_geojson",
    "field_from_layout",
    "path_feature",
    "read_field",
    "read_geojson",
    "read_yaml_field",
]
