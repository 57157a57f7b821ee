"""Plots. The only package of rigctl that imports matplotlib (checked by import-linter).

Modules: ``model`` (reference-model curves for ``rigctl model``), ``analysis`` (the analysis
figures) and ``sine`` (peak-velocity F–V and loops of sine tests).
Every figure is written to a file (PNG or SVG) on the non-interactive Agg backend.
"""
