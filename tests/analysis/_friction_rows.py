"""Friction tables written in a test (``characteristics.FRICTION_COLUMNS``): one row per
constant-velocity region of one direction, every row "ok", the values given."""

from __future__ import annotations

import numpy as np
import pandas as pd

from rigctl.analysis.characteristics import FRICTION_COLUMNS


def friction_table(
    direction: str,
    velocity_m_s: np.ndarray,
    friction_N: np.ndarray,
    pressure_rate_N_s: np.ndarray,
    *,
    se_N: float = 0.1,
    n_used: int = 500,
    p_strut_mean_Pa: np.ndarray | float = np.nan,
) -> pd.DataFrame:
    """The regions' rows of ``direction`` (signed values as given), at 1.0 A on accumulator 1,
    one second apart, each of ``n_used`` samples with a spread of 3 N."""
    n = np.asarray(pressure_rate_N_s).size
    return pd.DataFrame(
        {
            "direction": direction,
            "velocity_m_s": velocity_m_s,
            "friction_N": friction_N,
            "friction_std_N": 3.0,
            "friction_se_N": se_N,
            "n_used": n_used,
            "n_rejected": 0,
            "cvv_current_A": 1.0,
            "accumulators": "1",
            "region": np.arange(n),
            "t_start_s": np.arange(n, dtype=float),
            "status": "ok",
            "pressure_rate_N_s": pressure_rate_N_s,
            "rate_error_N": np.nan,
            "friction_zero_rate_N": np.nan,
            "friction_zero_rate_se_N": np.nan,
            "p_strut_mean_Pa": p_strut_mean_Pa,
        },
        columns=FRICTION_COLUMNS,
    )
