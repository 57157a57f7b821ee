"""Analysis of recorded runs: what a suspension engineer reads from a bench day.

From a run (``rigctl.recording.load_run``): velocity and constant-velocity regions, force–velocity
points from the pressure drop and the load cell, blow-off points and flutter, friction, spring
curves, force–displacement loops, and the reference model driven by the measurement (thesis
sections 3.3, 4.1.5, 4.2, 4.4). Every gap, missing channel or disagreement is a ``Finding``.

Public API:

* ``analyze_run(path, options=None, progress=None) -> Analysis``; ``analyze_samples(...)`` for
  tables already in memory; ``AnalysisOptions`` (velocity bandwidth, region settings, model on
  or off, gas-charge record, the ``RigFile`` of ``--rig FILE``, reference velocities, the F–V
  figure's currents);
* ``resolve_constants(metadata, time_ns, ...) -> Constants``: every physical constant with its
  source (the run's records or the rig file); refused when a result needs one neither gives;
* ``write_analysis(analysis, out_dir, fmt="png", mat=False)``: CSV tables, figures,
  ``report.html`` and optionally ``analysis.mat``;
* ``run_infos(analyses, files, labels=None)`` (each run's key A, B, ..., label and rig),
  ``rig_warnings(infos)``, ``compare_tables(analyses, keys)``,
  ``write_compare(analyses, infos, out_dir)``.

Modules: ``constants`` (where every constant comes from), ``headline`` (the numbers read
first), ``findings``, ``conditioning`` (channel alignment, velocity), ``regions``
(constant-velocity regions and their segments), ``fv`` (F–V points), ``characteristics``
(blow-off, friction, spring, loops), ``model_comparison`` (measurement against the reference
model), ``pipeline``, ``report``, ``compare_runs`` (runs side by side, ``rigctl compare``),
``plots`` (the only place matplotlib is imported).
"""

from rigctl.analysis.compare_runs import compare_tables, rig_warnings, run_infos, write_compare
from rigctl.analysis.constants import Constants, RigFile, resolve_constants
from rigctl.analysis.findings import Finding
from rigctl.analysis.pipeline import Analysis, AnalysisOptions, analyze_run, analyze_samples
from rigctl.analysis.report import write_analysis

__all__ = [
    "Analysis",
    "AnalysisOptions",
    "Constants",
    "Finding",
    "RigFile",
    "analyze_run",
    "analyze_samples",
    "compare_tables",
    "resolve_constants",
    "rig_warnings",
    "run_infos",
    "write_analysis",
    "write_compare",
]
