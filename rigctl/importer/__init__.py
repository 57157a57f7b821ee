"""Import: data from other benches (CSV, ASAM MDF4, another logger's MCAP) as a rigctl run.

``import_run(source, map_path, rig_path, out) -> ImportReport`` reads the columns the import map
names (``docs/import-map.md``), converts them to SI, and writes a run file that
``rigctl analyze`` reads like a run of the bench: samples, the rig file's constants, the sign
conventions, and an ``import`` record saying where every channel and constant came from.
``load_map(path) -> ImportMap`` reads and checks a map alone.

Modules: ``_map`` (the map file), ``_units`` (the unit strings known), ``_sources`` (the readers),
``_build`` (conversion, checks and the all-or-nothing write).
"""

from rigctl.importer._build import ImportReport, import_run
from rigctl.importer._map import ImportMap, load_map
from rigctl.importer._units import UNITS

__all__ = ["UNITS", "ImportMap", "ImportReport", "import_run", "load_map"]
