"""``reproduce --quick``: the claim table is complete, well formed, the exact claims hold, and every
row that is not within its tolerance is explained by evidence computed in the run or names what
was tried.

The quick path runs every experiment with shorter closed-loop records; the claims that do not
depend on settling (tables, model figures, friction statements) must hold exactly as in the
full run, with the tolerances the rows state (half a unit of the last printed digit unless a
row says why not). The evidence rows (3.4.4, 5.1.2, 7.2) are computed the same in both runs.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from scan_nodes.analysis.report_numbers import PHASE_LEADS_7_2, SMALL_MIRROR_ACCURACY, TRANSFER_FUNCTIONS
from scan_nodes.analysis.reproduce import (
    LEAD_TOLERANCE_DEG,
    STATUSES,
    Row,
    bound_row,
    explain,
    half_unit,
    matching_readings,
    model_choice_explanation,
    plan_row,
    printed_candidates_explanation,
    printed_row,
    transition_explanation,
)
from scan_nodes.cli import reproduce as reproduce_cli
from scan_nodes.core.actuator import SMALL_MIRROR
from scan_nodes.core.closedloop import MirrorScenario, ScenarioConfig, simulate
from scan_nodes.core.controller import ControllerConfig
from scan_nodes.core.demand import default_demand
from scan_nodes.core.phaselead import auto_phase_shift_deg, steady_lag_deg

KEYS = {"claim", "report", "project", "unit", "definition", "difference", "tolerance", "within", "status", "explanation",
        "evidence"}


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> tuple[Path, list[dict]]:
    out = tmp_path_factory.mktemp("repro")
    assert reproduce_cli.main(["--out", str(out), "--quick"]) == 0
    return out, json.loads((out / "reproduction.json").read_text())


def _rows(rows: list[dict], section_prefix: str) -> list[dict]:
    return [r for r in rows if r["section"].startswith(section_prefix)]


def _claims_table(md: str) -> list[str]:
    """The claim table's lines of the markdown (header, rule and one line per claim)."""
    lines = md.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| section |"))
    end = next(i for i in range(start, len(lines)) if not lines[i].startswith("|"))
    return lines[start:end]


def test_outputs_written(quick) -> None:
    out, rows = quick
    assert all(KEYS <= set(r) and isinstance(r["within"], bool) for r in rows)
    md = (out / "reproduction.md").read_text()
    assert len(_claims_table(md)) == len(rows) + 2  # header, rule, one line per claim
    assert (out / "phase_shift_odd_passes.png").stat().st_size > 10_000


def test_three_statuses_counted_in_the_markdown(quick) -> None:
    out, rows = quick
    assert {r["status"] for r in rows} <= set(STATUSES)
    assert all(r["within"] == (r["status"] == "within") for r in rows)
    counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    md = (out / "reproduction.md").read_text()
    assert (f"{counts['within']} within their tolerance, {counts['explained']} explained, {counts['outside']} outside, "
            f"of {len(rows)} claims.") in md
    table = _claims_table(md)[2:]
    assert sum("| explained |" in line for line in table) == counts["explained"]
    assert sum("| **outside** |" in line for line in table) == counts["outside"]


def test_every_outside_row_names_what_was_tried(quick) -> None:
    _, rows = quick
    outside = [r for r in rows if r["status"] == "outside"]
    assert outside, "the report has figures no candidate reproduces: they must show as outside"
    for r in outside:
        assert "tried" in r["explanation"] and r["evidence"], r["claim"]


def test_explained_rows_carry_evidence(quick) -> None:
    _, rows = quick
    explained = [r for r in rows if r["status"] == "explained"]
    assert explained
    for r in explained:
        assert r["explanation"] and r["evidence"] and not r["within"], r["claim"]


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
# The report's small-mirror Bode figure is the simplified model's (see the next tests).
KNOWN_MISMATCHES = {"|W(j 2 pi 20)| of the small mirror, order 3", "steady amplitude of the small mirror under 5 V at 20 Hz, order 3"}


def test_exact_claims_hold(quick) -> None:
    _, rows = quick
    exact = [r for r in rows if r["section"] in EXACT_SECTIONS]
    assert len(exact) > 100
    assert {r["claim"] for r in exact if not r["within"]} == KNOWN_MISMATCHES
    assert all(r["status"] == "explained" for r in exact if r["claim"] in KNOWN_MISMATCHES)


def _printed_bode(mirror: str, order: int, frequency_hz: float) -> float:
    """|K / (a0 s^n + ... + 1)| at s = j 2 pi f, straight from the printed strings."""
    (k, den), = [(k, den) for _sec, m, d, o, k, den in TRANSFER_FUNCTIONS if (m, d, o) == (mirror, "nominal", order)]
    s = 2j * math.pi * frequency_hz
    poly = sum(float(a) * s ** (len(den) - n) for n, a in enumerate(den)) + 1.0
    return abs(float(k) / poly)


def _physical_bode(order: int, frequency_hz: float) -> float:
    """|W| of the small mirror from its physical parameters: Kt / ((Lm s + Rm)(J s^2 + h s + c) + Kt Kb s)."""
    p = SMALL_MIRROR
    s = 2j * math.pi * frequency_hz
    lm = p.Lm if order == 3 else 0.0
    return abs(p.Kt / ((lm * s + p.Rm) * (p.J * s * s + p.h * s + p.c) + p.Kt * p.Kb * s))


def test_small_mirror_bode_rows_are_held_to_both_models_values(quick) -> None:
    """3.4.4: the explanation's values are both models' |W(j 2 pi 20)|, from the printed and the physical parameters."""
    _, rows = quick
    by_claim = {r["claim"]: r for r in rows}
    for claim in ("|W(j 2 pi 20)| of the small mirror, order 3", "|W(j 2 pi 20)| of the small mirror, order 2"):
        ev = by_claim[claim]["evidence"]
        # Recomputed here from the same numbers by other code: equal to rounding.
        assert ev["order 3, report's printed K and a0..a2"] == pytest.approx(_printed_bode("small", 3, 20.0), rel=1e-12)
        assert ev["order 2, report's printed K and a0, a1"] == pytest.approx(_printed_bode("small", 2, 20.0), rel=1e-12)
        assert ev["order 3, project model"] == pytest.approx(_physical_bode(3, 20.0), rel=1e-12)
        assert ev["order 2, project model"] == pytest.approx(_physical_bode(2, 20.0), rel=1e-12)
        # The printed coefficients carry 5 significant digits: the two order-3 values agree to 1e-4 relative.
        assert ev["order 3, project model"] == pytest.approx(ev["order 3, report's printed K and a0..a2"], rel=1e-4)
    # The evidence decides: the simplified model's value prints as 0.00717, the order-3 one as 0.00713.
    assert f"{_physical_bode(2, 20.0):.3g}" == "0.00717" and f"{_physical_bode(3, 20.0):.3g}" == "0.00713"
    assert by_claim["|W(j 2 pi 20)| of the small mirror, order 3"]["status"] == "explained"
    assert by_claim["|W(j 2 pi 20)| of the small mirror, order 2"]["status"] == "within"
    amplitude = by_claim["steady amplitude of the small mirror under 5 V at 20 Hz, order 3"]
    assert amplitude["status"] == "explained"
    assert amplitude["evidence"]["order 2, project model"] == pytest.approx(5 * math.degrees(_physical_bode(2, 20.0)), rel=1e-12)


def test_model_choice_rule_rejects_a_figure_neither_model_gives() -> None:
    assert model_choice_explanation("0.00717", {"order 3": 0.0071277}, {"order 2": 0.0071716})[0]
    assert not model_choice_explanation("0.00717", {"order 3": 0.0071277}, {"order 2": 0.0071760})[0]
    # Both models printing the same figure explain nothing about which one the report used.
    assert not model_choice_explanation("0.0072", {"order 3": 0.0071777}, {"order 2": 0.0071716})[0]
    row = printed_row("s", "c", "0.00717", 0.0071277, "rad/V", "d")
    assert explain(row, True, "why", {"x": 1.0}).status == "explained"
    assert explain(printed_row("s", "c", "0.00717", 0.0071716, "rad/V", "d"), True, "why", {}).status == "within"
    assert explain(printed_row("s", "c", "0.00717", 0.0071277, "rad/V", "d"), False, "tried", {}).status == "outside"


def test_accuracy_rows_are_held_to_their_candidates(quick) -> None:
    """5.1.2.2: explained exactly when a listed candidate prints as the figure; every row lists 30 candidates."""
    _, rows = quick
    accuracy = _rows(rows, "5.1.2.2")
    assert [r["report"] for r in accuracy] == [float(p) for *_, p in SMALL_MIRROR_ACCURACY]
    for r in accuracy:
        printed = f"{r['report']:g}"
        assert len(r["evidence"]) == 30
        matched = any(abs(v - r["report"]) <= half_unit(printed) * (1 + 1e-9) for v in r["evidence"].values())
        assert r["status"] == ("within" if r["within"] else "explained" if matched else "outside")


def test_accuracy_candidate_recomputed_from_the_trace(quick) -> None:
    """One candidate by hand: the 0.1 ms linear loop's largest |angle| over [0.15, 0.3] s minus 3.57 deg."""
    _, rows = quick
    (row,) = [r for r in _rows(rows, "5.1.2.2") if "0.1 ms, linear" in r["claim"]]
    ms = MirrorScenario(default_demand("small", sample_period_s=1e-4), ControllerConfig("small", u0_v=20.0, control_period_s=1e-4),
                        friction_tc_nm=0.0, plant_period_s=1e-4)
    tr = simulate(ScenarioConfig({"small": ms}, duration_s=0.3)).mirrors["small"]
    window = (tr.t >= 0.15 - 1e-9) & (tr.t <= 0.3 + 1e-9)
    assert row["evidence"]["peak_excess [0.15, 0.3] s"] == pytest.approx(np.max(np.abs(np.degrees(tr.angle[window]))) - 3.57, abs=1e-12)


def test_candidate_rule_matches_only_within_the_printed_rounding() -> None:
    assert printed_candidates_explanation("0.0217", {"a": 0.03, "b": 0.02174}, "deg")[0]
    assert not printed_candidates_explanation("0.0217", {"a": 0.03, "b": 0.02176}, "deg")[0]
    ok, text = printed_candidates_explanation("0.5", {"peak-to-peak": 0.408, "largest": 0.215}, "deg")
    assert not ok and "tried 2" in text and "nearest: peak-to-peak" in text
    assert printed_candidates_explanation("0.5", {"peak-to-peak": 0.45}, "deg")[0]


def test_transition_rule_needs_a_candidate_other_than_the_primary() -> None:
    base = {"first within 0.01 deg": 0.0216, "first at the demand": 0.0145, "time_to_steady_s": 0.0195,
            "largest |angle - plan angle|": 0.426}
    assert not transition_explanation(0.016257, 3.57, base)[0]
    assert transition_explanation(0.016257, 3.57, {**base, "first at the demand": 0.0160})[0]
    assert transition_explanation(0.016257, 3.57, {**base, "largest |angle - plan angle|": 0.35})[0]
    # The primary alone decides within/outside; it never explains its own row.
    assert not transition_explanation(0.016257, 3.57, {**base, "first within 0.01 deg": 0.0163})[0]
    assert not transition_explanation(0.016257, 3.57, {**base, "first at the demand": None})[0]


def test_section_5_1_2_wording_rows_list_their_candidates(quick) -> None:
    _, rows = quick
    around = [r for r in _rows(rows, "5.1.2.1") if "around 0.5 deg" in r["claim"]]
    assert len(around) == 2
    for r in around:
        assert len(r["evidence"]) == 12 and r["tolerance"] == pytest.approx(0.05)
        matched = any(abs(v - 0.5) <= 0.05 for v in r["evidence"].values())
        assert r["status"] == ("within" if r["within"] else "explained" if matched else "outside")
    close = [r for r in rows if "to the time-optimal transition" in r["claim"]]
    assert len(close) == 8 and all(len(r["evidence"]) == 4 for r in close)


def test_lead_rows_are_held_to_the_readings(quick) -> None:
    """7.2: explained exactly when one reading gives both printed leads within the tolerance; that reading is named."""
    out, rows = quick
    leads = [r for r in _rows(rows, "7.2") if r["claim"].startswith("phase shift")]
    assert len(leads) == 2 and all(r["tolerance"] == LEAD_TOLERANCE_DEG for r in leads)
    by_mirror = {m: next(r for r in leads if f"of the {m} mirror" in r["claim"]) for m in PHASE_LEADS_7_2}
    labels = [k[len("lead, "):] for k in by_mirror["large"]["evidence"] if k.startswith("lead, ")]
    assert len(labels) == 16
    both = [lbl for lbl in labels
            if all(abs(by_mirror[m]["evidence"][f"lead, {lbl}"] - float(p)) <= LEAD_TOLERANCE_DEG for m, p in PHASE_LEADS_7_2.items())]
    for r in leads:
        assert r["status"] == ("explained" if both else "outside")
        assert all(lbl in r["explanation"] for lbl in both)
        # The automatic lead is the row's own value, and the lead table of the markdown shows every reading.
        assert r["project"] == pytest.approx(r["evidence"]["lead, fit vs demand sinusoid, output every 0.1 ms, with friction"])
    md = (out / "reproduction.md").read_text()
    assert all(f"| {lbl} |" in md for lbl in labels)
    # What the study found on this model: the 4 ms zero crossings against the demand, with friction.
    assert both == ["zero crossings vs demand sinusoid, output every 4 ms, with friction"]


def test_matching_readings_needs_every_mirror() -> None:
    a, b = "reading a", "reading b"
    study = {"large": [SimpleNamespace(reading=a, lead_deg=9.57), SimpleNamespace(reading=b, lead_deg=9.58)],
             "small": [SimpleNamespace(reading=a, lead_deg=49.15), SimpleNamespace(reading=b, lead_deg=49.17)]}
    assert matching_readings(study, {"large": "9.58", "small": "49.11"}) == [a]
    assert matching_readings(study, {"large": "9.58", "small": "49.11"}, tolerance_deg=0.03) == []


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
