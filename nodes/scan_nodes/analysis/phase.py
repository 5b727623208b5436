"""The automatic phase lead, for the analysis: it lives in the core (:mod:`scan_nodes.core.phaselead`).

The run description resolves ``phase_shift_deg: auto`` before a run with the same function, so
a study of the lead here and the lead a run uses are one computation.
"""

from __future__ import annotations

from scan_nodes.core.phaselead import (  # noqa: F401 - this module's interface
    DEFAULT_MAX_ITERATIONS,
    DEFAULT_TOLERANCE_DEG,
    PhaseIteration,
    auto_phase_shift_deg,
    phase_shift_iterations,
    steady_lag_deg,
)
