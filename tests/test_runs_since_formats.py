"""`rigctl runs list --since/--until` take a date year first (YYYY-MM-DD) or an ISO 8601 time,
as their help and errors say; a day and month in another order (25.12.2026, 12/26/2026), which
pandas would read, is refused as ambiguous, with the forms allowed."""

from __future__ import annotations

import pytest

from tests.conftest import run_cli


def _said(res) -> str:
    return " ".join((res.stdout + res.stderr).split())


@pytest.mark.parametrize("option", ["--since", "--until"])
@pytest.mark.parametrize("text", ["25.12.2026", "12/26/2026", "26/12/2026", "12-26-2026"])
def test_a_day_and_month_in_another_order_is_refused(tmp_path, option, text):
    res = run_cli("runs", "list", tmp_path, option, text, columns=400)
    assert res.returncode == 2, res.stdout + res.stderr
    said = _said(res)
    assert f"{option}: is not a date written year first" in said and "ambiguous" in said
    assert f"got '{text}'" in said and "YYYY-MM-DD or an ISO 8601 time" in said


@pytest.mark.parametrize("text", ["2026-12-25", "2026-12-25T14:30Z", "2026-12-25 14:30"])
def test_year_first_dates_and_times_are_taken(tmp_path, text):
    res = run_cli("runs", "list", tmp_path, "--since", text, columns=400)
    said = _said(res)
    assert "not a date" not in said
    assert "no run catalogue" in said  # it got as far as the (empty) folder
