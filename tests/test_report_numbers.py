"""Every number of ``analysis/report_numbers.py`` is printed in the report, with the same digits.

The analysis and the tests take the report's numbers from that one module; this test holds the
module to the report's text (B. Penev, "Analysis of the possibility for time optimal control of
the scanning system", ver. 3.02). The report is not part of the repository (it carries no
licence to copy it): the test reads it from ``$SCANNER_REPORT`` or from
``../shared/seed/scanner-report.md`` beside the checkout, and is skipped without it.

Tolerance: none. A printed string must appear as a number of the text with exactly its digits
(``0.00685`` is not ``0.006846``; ``3.4146e-8`` is the report's ``3.4146\\text{e-}008``); the rows
of Table 2 and the solutions of Tables 3-8 must appear in their own table.
"""

from __future__ import annotations

import os
import re
from decimal import Decimal
from pathlib import Path

import pytest

from scan_nodes.analysis.report_numbers import (
    BODE_AMPLITUDES,
    EIGENVALUES,
    LARGE_MIRROR_TRACKING,
    PHASE_LEADS_7_2,
    POSITIONING_TABLES,
    SECOND_ORDER_FIGURES,
    SMALL_MIRROR_ACCURACY,
    SMALL_MIRROR_OSCILLATION_DEG,
    SMALL_MIRROR_OSCILLATION_VELOCITY_DEG_S,
    STATE_MATRICES,
    STICK_SLIP_STEADY_GAIN_DEG_PER_V,
    TABLE_2,
    TABLE_3_TEXT_INTERVALS,
    TRANSFER_FUNCTIONS,
    TRANSITION_TIME_BOUND_S,
)

REPO = Path(__file__).resolve().parent.parent


def report_path() -> Path | None:
    for candidate in (os.environ.get("SCANNER_REPORT"), REPO.parent / "shared" / "seed" / "scanner-report.md"):
        if candidate and Path(candidate).is_file():
            return Path(candidate)
    return None


REPORT = report_path()
pytestmark = pytest.mark.skipif(REPORT is None, reason="the report is not beside the checkout; set SCANNER_REPORT to its path")
NUMBER = re.compile(r"(?<![\w.])-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def normalised(text: str) -> str:
    """The report's LaTeX exponents (``3.4146\\text{e-}008``, ``\\mathrm{e}\\text{-}005``) as ``e-008``."""
    text = re.sub(r"\\mathrm\{e\}\\text\{-\}|\\text\{e-\}", "e-", text)
    return text.replace("\\text{-}", "-")


def numbers(text: str) -> set[tuple]:
    """Each number of ``text`` as its digits and exponent (``0.00685`` != ``0.006850``)."""
    return {Decimal(m).as_tuple() for m in NUMBER.findall(normalised(text))}


def printed(value: str) -> tuple:
    return Decimal(value).as_tuple()


@pytest.fixture(scope="module")
def text() -> str:
    assert REPORT is not None
    return REPORT.read_text(encoding="utf-8")


def block(text: str, start: str, end: str) -> str:
    """The text from the first ``start`` to the next ``end`` after it."""
    i = text.index(start)
    return text[i:text.index(end, i + len(start))]


def test_the_number_reader_tells_digits_apart() -> None:
    found = numbers(r"$a = 3.4146\text{e-}008$, 0.00685 and 5.6911e-005; 2.0\text{e-}8 | -1.72 |")
    assert {printed("3.4146e-8"), printed("0.00685"), printed("5.6911e-5"), printed("-1.72")} <= found
    assert printed("0.006850") not in found and printed("0.006846") not in found


def test_table_2_rows_are_the_reports(text: str) -> None:
    table = normalised(block(text, "**Table 2.", "**End of Table 2.**"))
    rows = {tuple(cell.strip() for cell in line.strip().strip("|").split("|")) for line in table.splitlines() if line.startswith("|")}
    assert len(TABLE_2) == 101
    assert [row for row in TABLE_2 if row not in rows] == []


@pytest.mark.parametrize("table", POSITIONING_TABLES, ids=[t.label for t in POSITIONING_TABLES])
def test_positioning_tables_are_the_reports(text: str, table) -> None:
    name = table.label.split(",")[0]  # "Table 3"
    # The table's own block: from its caption to the next caption (Tables 3 and 4 are a pair).
    start = re.search(rf"\*\*{name}\.", text)
    assert start is not None, name
    following = re.search(r"\*\*Table \d+\.", text[start.end():])
    own = text[start.start():start.end() + (following.start() if following else len(text))]
    found = numbers(own)
    missing = [v for v in (*table.intervals, table.total) if printed(v) not in found]
    assert missing == [], f"{table.label}: {missing} not printed in {name}"


def test_the_text_digits_of_table_3_are_the_reports(text: str) -> None:
    found = numbers(block(text, "## 4.1 Approach", "**Table 3."))
    assert [v for v in TABLE_3_TEXT_INTERVALS if printed(v) not in found] == []


def test_every_other_printed_number_is_in_the_report(text: str) -> None:
    found = numbers(text)
    values = [k for *_, k, _ in TRANSFER_FUNCTIONS]
    values += [a for *_, den in TRANSFER_FUNCTIONS for a in den]
    values += [v for _, w, ws, amp in BODE_AMPLITUDES.values() for v in (w, ws, amp) if v is not None]
    values += [row[-1] for row in SMALL_MIRROR_ACCURACY]
    values += list(PHASE_LEADS_7_2.values())
    values += [v for m in STATE_MATRICES for v in (*m.a.values(), *m.b.values())]
    values += [v for *_, real, imag in EIGENVALUES for v in (*real, *imag) if v is not None]
    values += [v for _, figures in SECOND_ORDER_FIGURES.values() for v in figures.values()]
    values += [v for claims in LARGE_MIRROR_TRACKING.values() for v in claims]
    values += [STICK_SLIP_STEADY_GAIN_DEG_PER_V, SMALL_MIRROR_OSCILLATION_DEG, TRANSITION_TIME_BOUND_S]
    values += list(SMALL_MIRROR_OSCILLATION_VELOCITY_DEG_S.values())
    missing = [v for v in values if printed(v) not in found]
    assert missing == []
