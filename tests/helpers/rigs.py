"""Rig variants for tests: the packaged rig with the simulated bench's own effects off."""

from __future__ import annotations

from dataclasses import replace

from rigctl.rig._bench_config import BenchEffects
from rigctl.rig.config import RigConfig


def without_effects(rig: RigConfig) -> RigConfig:
    """``rig`` with every ``[sim.*]`` effect off: the bench runs the reference model's
    hydraulics and records the commanded CVV current exactly (``rigctl.rig.sim``)."""
    return replace(rig, sim_effects=BenchEffects())
