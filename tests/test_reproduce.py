"""``reproduce --quick``: the claim table is complete, well formed, and the exact claims hold.

The quick path runs every experiment with shorter closed-loop records; the claims that do not
depend on settling (tables, model figures, friction statements) must hold exactly as in the
full run, with the tolerances the rows state (half a unit of the last printed digit unless a
row says why not).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from scan_nodes.analysis.phase import auto_phase_shift_deg, steady_lag_deg
from scan_nodes.analysis.reproduce import Row, bound_row, half_unit, plan_row, printed_row
from scan_nodes.cli import reproduce as reproduce_cli
from scan_nodes.core.closedloop import MirrorScenario
from scan_nodes.core.controller import ControllerConfig
from scan_nodes.core.demand import default_demand

KEYS = {"claim", "report", "project", "unit", "definition", "difference", "tolerance", "within"}


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> tuple[Path, list[dict]]:
    out = tmp_path_factory.mktemp("repro")
    assert reproduce_cli.main(["--out", str(out), "--quick"]) == 0
    return out, json.loads((out / "reproduction.json").read_text())


def _rows(rows: list[dict], section_prefix: str) -> list[dict]:
    return [r for r in rows if r["section"].startswith(section_prefix)]


def test_outputs_written(quick) -> None:
    out, rows = quick
    assert all(KEYS <= set(r) and isinstance(r["within"], bool) for r in rows)
    md = (out / "reproduction.md").read_text()
    assert md.count("\n| ") == len(rows) + 1  # header + one line per claim
    assert (out / "phase_shift_odd_passes.png").stat().st_size > 10_000


def test_every_report_claim_group_is_covered(quick) -> None:
    _, rows = quick
    for prefix, n in [("2, Table 2", 4), ("4.1.1, Table 3", 7), ("4.1.1, Table 4", 7), ("4.2.2, Table 5", 4), ("4.2.2, Table 6", 4),
                      ("5.1.1, Table 7", 4), ("5.1.1, Table 8", 4), ("3.5", 8), ("4.2.3.2", 8), ("5.1.2.2", 4), ("7.2", 4)]:
        assert len(_rows(rows, prefix)) == n, prefix
    claims = " ".join(r["claim"] for r in rows)
    for number in ("0.46", "0.35", "0.57", "1.24", "0.0217", "0.1181", "0.0775", "0.1759", "9.58", "49.11", "0.2 s"):
        assert number in claims


EXACT_SECTIONS = {"2, Table 2", "3.3", "3.3.1", "3.3.2", "3.4.1", "3.4.2", "3.4.3", "3.4.4", "4.1", "4.1.1", "4.2.1", "5.1",
                  "3.5", "3.5, Figure 20", "4.1.1, Table 3", "4.1.1, Table 4", "4.2.2, Table 5", "4.2.2, Table 6",
                  "5.1.1, Table 7", "5.1.1, Table 8"}
# The report's small-mirror Bode figure is the simplified model's (see the next test).
KNOWN_MISMATCHES = {"|W(j 2 pi 20)| of the small mirror, order 3", "steady amplitude of the small mirror under 5 V at 20 Hz, order 3"}


def test_exact_claims_hold(quick) -> None:
    _, rows = quick
    exact = [r for r in rows if r["section"] in EXACT_SECTIONS]
    assert len(exact) > 100
    assert [r["claim"] for r in exact if not r["within"] and r["claim"] not in KNOWN_MISMATCHES] == []


def test_small_mirror_order_3_bode_figure_is_reported_as_not_matching(quick) -> None:
    """The report's 0.00717 is the simplified model's value; the table must say so, not hide it."""
    _, rows = quick
    by_claim = {r["claim"]: r for r in rows}
    assert not by_claim["|W(j 2 pi 20)| of the small mirror, order 3"]["within"]
    assert by_claim["|W(j 2 pi 20)| of the small mirror, order 2"]["within"]


def test_accuracy_rows_name_their_definition(quick) -> None:
    _, rows = quick
    for r in _rows(rows, "5.1.2.2"):
        assert "best of the candidates" in r["definition"]
        assert r["within"] or "NO candidate definition matches" in r["definition"]


def test_row_helpers_can_fail() -> None:
    assert printed_row("s", "c", "0.57", 0.5749, "deg", "d").within
    assert not printed_row("s", "c", "0.57", 0.5751, "deg", "d").within
    assert half_unit("0.00041643") == pytest.approx(5e-9)
    assert not bound_row("s", "c", 0.2, 0.2, "s", "d", "r").within
    assert not bound_row("s", "c", 0.2, None, "s", "d", "r").within
    # 1e-4 relative wins over the rounding for a plan figure with many digits.
    assert plan_row("s", "c", "0.088324", 0.0883258, "d").within
    assert not plan_row("s", "c", "0.088324", 0.0884, "d").within
    assert isinstance(printed_row("s", "c", "1", 1.0, "-", "d"), Row)


def test_auto_phase_shift_synchronises_and_is_deterministic() -> None:
    ms = MirrorScenario(default_demand("large"), ControllerConfig("large", u0_v=20.0, control_period_s=1e-3), plant_period_s=1e-3)
    shift = auto_phase_shift_deg(ms, max_iterations=3)
    assert shift == auto_phase_shift_deg(ms, max_iterations=3)
    # The loop lags by several degrees without a shift, and by (almost) nothing with it.
    assert steady_lag_deg(ms, 0.0).lag_deg > 3.0
    assert abs(steady_lag_deg(ms, shift).lag_deg) < 0.1


def test_auto_phase_shift_rejects_square_demand() -> None:
    ms = MirrorScenario(default_demand("large", waveform="square"), ControllerConfig("large", control_period_s=1e-3))
    with pytest.raises(ValueError, match="sine or cosine"):
        auto_phase_shift_deg(ms)
