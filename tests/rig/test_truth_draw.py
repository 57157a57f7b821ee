"""Randomised true struts: seeded, within their stated bands, and reachable from a rig file."""

from __future__ import annotations

import pytest

from rigctl.errors import ConfigError
from rigctl.model.params import StrutParams
from rigctl.rig.config import load_rig
from rigctl.rig.truth import BANDS, draw, within_bands

NOMINAL = StrutParams()


@pytest.mark.parametrize("seed", range(12))
def test_every_parameter_within_its_band(seed):
    dev = within_bands(draw(seed, NOMINAL), NOMINAL)
    bands = {name: band for group, band in BANDS.items() for name in group.split(",")}
    assert set(dev) == set(bands)
    for name, d in dev.items():
        assert abs(d) <= bands[name] + 1e-12, name


def test_same_seed_same_strut_other_seed_other_strut():
    assert draw(4) == draw(4)
    assert draw(4) != draw(5)
    # the CVV polynomial keeps its shape: its four coefficients share one factor
    dev = within_bands(draw(4), NOMINAL)
    cvv = [dev[n] for n in ("cvv_area_c3_m2_A3", "cvv_area_c2_m2_A2", "cvv_area_c1_m2_A")]
    assert cvv == pytest.approx([cvv[0]] * 3)


def test_draws_spread_over_the_band():
    # 200 uniform draws on ±3 %: the extremes come within 10 % of the band's ends
    devs = [within_bands(draw(s), NOMINAL)["acc1_charge_pressure_Pa"] for s in range(200)]
    assert max(devs) > 0.027 and min(devs) < -0.027


def test_rig_file_option_and_explicit_truth_on_top(tmp_path):
    base = load_rig().source_text
    text = base.replace("seed = 1\n", "seed = 1\ntruth_draw_seed = 9\n", 1)
    path = tmp_path / "rig.toml"
    path.write_text(text)
    rig = load_rig(path)
    drawn = draw(9, rig.model)
    assert rig.sim_truth_draw_seed == 9
    assert rig.sim_truth.blowoff_area_compression_m2 == drawn.blowoff_area_compression_m2
    # [sim.truth] of the packaged file still wins where it says something
    assert rig.sim_truth.acc1_charge_pressure_Pa == 6.42e6
    path.write_text(text.replace("truth_draw_seed = 9", "truth_draw_seed = -1"))
    with pytest.raises(ConfigError, match="out of range") as err:
        load_rig(path)
    assert err.value.field.endswith("truth_draw_seed")
