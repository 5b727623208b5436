"""Numbers printed in the report that reproduce compares with (strings keep the printed digits).

- :data:`TABLE_2` (section 2): time (s), large and small mirror positions (deg), horizontal and
  vertical position in the scan plane at 200 m (m), as printed (101 rows, 0 .. 0.4 s every 4 ms);
- :data:`STATE_MATRICES`, :data:`TRANSFER_FUNCTIONS`, :data:`EIGENVALUES` and
  :data:`SECOND_ORDER_FIGURES` (sections 3.3-5.1): the models' printed matrix entries, gains and
  denominators, eigenvalues and second-order figures;
- :data:`BODE_AMPLITUDES` (section 3.4.4): the printed frequency-response amplitudes;
- :data:`POSITIONING_TABLES` (sections 4.1.1, 4.2.2, 5.1.1: Tables 3-8) and
  :data:`TABLE_3_TEXT_INTERVALS` (the same solution with more digits in the text of 4.1.1);
- :data:`STICK_SLIP_STEADY_GAIN_DEG_PER_V` (section 3.5), the small mirror's oscillation of
  5.1.2.1 (:data:`SMALL_MIRROR_OSCILLATION_DEG`, :data:`SMALL_MIRROR_OSCILLATION_VELOCITY_DEG_S`),
  :data:`TRANSITION_TIME_BOUND_S` (sections 6, 8);
- :data:`LARGE_MIRROR_TRACKING` (section 4.2.3.2), :data:`SMALL_MIRROR_ACCURACY` (section
  5.1.2.2) and :data:`PHASE_LEADS_7_2` (section 7.2);
- the periods of the report's loops: :data:`DEMAND_HOLD_S` (the 4 ms demand sampling),
  :data:`CONTROL_4MS_S`, :data:`CONTROL_1MS_S`, :data:`CONTROL_0_1MS_S`.

Every printed string here is checked against the report's text by ``tests/test_report_numbers.py``;
the analysis and the tests take these numbers from here (defaults of the nodes, such as the
friction level, are the core's: :mod:`scan_nodes.core.params` and the config classes).
"""

from __future__ import annotations

from typing import NamedTuple

from scan_nodes.core.demand import DEMAND_SAMPLE_PERIOD_S

# The report's loop periods (s). The demand is sampled and held every 4 ms (imposed by the
# scanning system, section 7.2); the controllers run at 4 ms, 1 ms or 0.1 ms (sections 4.2.3,
# 5.1.2, 6, 7.2); dual rate is the 4 ms demand with 1 ms control.
DEMAND_HOLD_S = DEMAND_SAMPLE_PERIOD_S
CONTROL_4MS_S = 4e-3
CONTROL_1MS_S = 1e-3
CONTROL_0_1MS_S = 1e-4

TABLE_2: tuple[tuple[str, str, str, str, str], ...] = (
    ("0.000", "8.35", "0.00", "60.00", "0.00"),
    ("0.004", "8.33", "-1.72", "59.88", "-12.57"),
    ("0.008", "8.28", "-3.01", "59.50", "-22.07"),
    ("0.012", "8.20", "-3.56", "58.88", "-26.10"),
    ("0.016", "8.09", "-3.23", "58.01", "-23.61"),
    ("0.020", "7.94", "-2.10", "56.91", "-15.28"),
    ("0.024", "7.76", "-0.45", "55.57", "-3.25"),
    ("0.028", "7.56", "1.31", "54.00", "9.52"),
    ("0.032", "7.32", "2.75", "52.22", "19.94"),
    ("0.036", "7.05", "3.51", "50.24", "25.41"),
    ("0.040", "6.76", "3.40", "48.05", "24.53"),
    ("0.044", "6.43", "2.44", "45.69", "17.57"),
    ("0.048", "6.09", "0.89", "43.15", "6.35"),
    ("0.052", "5.72", "-0.89", "40.44", "-6.33"),
    ("0.056", "5.32", "-2.44", "37.59", "-17.43"),
    ("0.060", "4.91", "-3.40", "34.60", "-24.20"),
    ("0.064", "4.47", "-3.51", "31.49", "-24.94"),
    ("0.068", "4.02", "-2.75", "28.27", "-19.48"),
    ("0.072", "3.56", "-1.31", "24.95", "-9.27"),
    ("0.076", "3.07", "0.45", "21.54", "3.15"),
    ("0.080", "2.58", "2.10", "18.06", "14.76"),
    ("0.084", "2.08", "3.23", "14.52", "22.74"),
    ("0.088", "1.56", "3.56", "10.93", "25.08"),
    ("0.092", "1.05", "3.01", "7.31", "21.17"),
    ("0.096", "0.52", "1.72", "3.66", "12.04"),
    ("0.100", "0.00", "0.00", "0.00", "0.00"),
    ("0.104", "-0.52", "-1.72", "-3.66", "-12.04"),
    ("0.108", "-1.05", "-3.01", "-7.31", "-21.17"),
    ("0.112", "-1.56", "-3.56", "-10.93", "-25.08"),
    ("0.116", "-2.08", "-3.23", "-14.52", "-22.74"),
    ("0.120", "-2.58", "-2.10", "-18.06", "-14.76"),
    ("0.124", "-3.07", "-0.45", "-21.54", "-3.15"),
    ("0.128", "-3.56", "1.31", "-24.95", "9.27"),
    ("0.132", "-4.02", "2.75", "-28.27", "19.48"),
    ("0.136", "-4.47", "3.51", "-31.49", "24.94"),
    ("0.140", "-4.91", "3.40", "-34.60", "24.20"),
    ("0.144", "-5.32", "2.44", "-37.59", "17.43"),
    ("0.148", "-5.72", "0.89", "-40.44", "6.33"),
    ("0.152", "-6.09", "-0.89", "-43.15", "-6.35"),
    ("0.156", "-6.43", "-2.44", "-45.69", "-17.57"),
    ("0.160", "-6.76", "-3.40", "-48.05", "-24.53"),
    ("0.164", "-7.05", "-3.51", "-50.24", "-25.41"),
    ("0.168", "-7.32", "-2.75", "-52.22", "-19.94"),
    ("0.172", "-7.56", "-1.31", "-54.00", "-9.52"),
    ("0.176", "-7.76", "0.45", "-55.57", "3.25"),
    ("0.180", "-7.94", "2.10", "-56.91", "15.28"),
    ("0.184", "-8.09", "3.23", "-58.01", "23.61"),
    ("0.188", "-8.20", "3.56", "-58.88", "26.10"),
    ("0.192", "-8.28", "3.01", "-59.50", "22.07"),
    ("0.196", "-8.33", "1.72", "-59.88", "12.57"),
    ("0.200", "-8.35", "0.00", "-60.00", "0.00"),
    ("0.204", "-8.33", "-1.72", "-59.88", "-12.57"),
    ("0.208", "-8.28", "-3.01", "-59.50", "-22.07"),
    ("0.212", "-8.20", "-3.56", "-58.88", "-26.10"),
    ("0.216", "-8.09", "-3.23", "-58.01", "-23.61"),
    ("0.220", "-7.94", "-2.10", "-56.91", "-15.28"),
    ("0.224", "-7.76", "-0.45", "-55.57", "-3.25"),
    ("0.228", "-7.56", "1.31", "-54.00", "9.52"),
    ("0.232", "-7.32", "2.75", "-52.22", "19.94"),
    ("0.236", "-7.05", "3.51", "-50.24", "25.41"),
    ("0.240", "-6.76", "3.40", "-48.05", "24.53"),
    ("0.244", "-6.43", "2.44", "-45.69", "17.57"),
    ("0.248", "-6.09", "0.89", "-43.15", "6.35"),
    ("0.252", "-5.72", "-0.89", "-40.44", "-6.33"),
    ("0.256", "-5.32", "-2.44", "-37.59", "-17.43"),
    ("0.260", "-4.91", "-3.40", "-34.60", "-24.20"),
    ("0.264", "-4.47", "-3.51", "-31.49", "-24.94"),
    ("0.268", "-4.02", "-2.75", "-28.27", "-19.48"),
    ("0.272", "-3.56", "-1.31", "-24.95", "-9.27"),
    ("0.276", "-3.07", "0.45", "-21.54", "3.15"),
    ("0.280", "-2.58", "2.10", "-18.06", "14.76"),
    ("0.284", "-2.08", "3.23", "-14.52", "22.74"),
    ("0.288", "-1.56", "3.56", "-10.93", "25.08"),
    ("0.292", "-1.05", "3.01", "-7.31", "21.17"),
    ("0.296", "-0.52", "1.72", "-3.66", "12.04"),
    ("0.300", "0.00", "0.00", "0.00", "0.00"),
    ("0.304", "0.52", "-1.72", "3.66", "-12.04"),
    ("0.308", "1.05", "-3.01", "7.31", "-21.17"),
    ("0.312", "1.56", "-3.56", "10.93", "-25.08"),
    ("0.316", "2.08", "-3.23", "14.52", "-22.74"),
    ("0.320", "2.58", "-2.10", "18.06", "-14.76"),
    ("0.324", "3.07", "-0.45", "21.54", "-3.15"),
    ("0.328", "3.56", "1.31", "24.95", "9.27"),
    ("0.332", "4.02", "2.75", "28.27", "19.48"),
    ("0.336", "4.47", "3.51", "31.49", "24.94"),
    ("0.340", "4.91", "3.40", "34.60", "24.20"),
    ("0.344", "5.32", "2.44", "37.59", "17.43"),
    ("0.348", "5.72", "0.89", "40.44", "6.33"),
    ("0.352", "6.09", "-0.89", "43.15", "-6.35"),
    ("0.356", "6.43", "-2.44", "45.69", "-17.57"),
    ("0.360", "6.76", "-3.40", "48.05", "-24.53"),
    ("0.364", "7.05", "-3.51", "50.24", "-25.41"),
    ("0.368", "7.32", "-2.75", "52.22", "-19.94"),
    ("0.372", "7.56", "-1.31", "54.00", "-9.52"),
    ("0.376", "7.76", "0.45", "55.57", "3.25"),
    ("0.380", "7.94", "2.10", "56.91", "15.28"),
    ("0.384", "8.09", "3.23", "58.01", "23.61"),
    ("0.388", "8.20", "3.56", "58.88", "26.10"),
    ("0.392", "8.28", "3.01", "59.50", "22.07"),
    ("0.396", "8.33", "1.72", "59.88", "12.57"),
    ("0.400", "8.35", "0.00", "60.00", "0.00"),
)


class ModelMatrices(NamedTuple):
    """The printed entries of one model's state matrix A and input vector B (indices from 0;
    the first row of A is always ``[0, 1, 0]`` and not listed)."""

    section: str
    mirror: str
    design: str
    order: int
    a: dict[tuple[int, int], str]
    b: dict[int, str]


STATE_MATRICES: tuple[ModelMatrices, ...] = (
    ModelMatrices("3.3", "small", "nominal", 3, {(1, 0): "-17571", (1, 1): "-42.857", (1, 2): "404.29", (2, 1): "-62.889",
                                                 (2, 2): "-1666.7"}, {2: "222.22"}),
    ModelMatrices("3.3.1", "small", "nominal", 2, {(1, 0): "-17571", (1, 1): "-58.11"}, {1: "53.90"}),
    ModelMatrices("3.4.1", "large", "nominal", 3, {(1, 0): "-314.29", (1, 1): "-4.0816", (1, 2): "57.755", (2, 1): "-62.889",
                                                   (2, 2): "-1666.7"}, {2: "222.22"}),
    ModelMatrices("3.4.3", "large", "nominal", 2, {(1, 0): "-314.29", (1, 1): "-6.261"}, {1: "7.7"}),
    ModelMatrices("4.1", "large", "damped", 2, {(1, 0): "-314.29", (1, 1): "-42.996"}, {}),
    ModelMatrices("4.1.1", "large", "damped", 3, {(1, 0): "-314.29", (1, 1): "-40.816", (1, 2): "57.755"}, {}),
    ModelMatrices("4.2.1", "large", "c0", 3, {(1, 0): "0", (1, 1): "-4.0816", (1, 2): "57.755", (2, 1): "-62.889",
                                              (2, 2): "-1666.7"}, {}),
    ModelMatrices("5.1", "small", "c0", 3, {(1, 0): "0", (1, 1): "-42.857", (1, 2): "404.29", (2, 1): "-62.889",
                                            (2, 2): "-1666.7"}, {}),
)

# The eigenvalues of A as printed: (section, mirror, design, order, real parts, |imaginary
# parts|), a conjugate pair printed once and listed twice, None for a real eigenvalue.
EIGENVALUES: tuple[tuple[str, str, str, int, tuple[str, ...], tuple[str | None, ...]], ...] = (
    ("3.3.2", "small", "nominal", 3, ("-29.282", "-29.282", "-1651"), ("129.93", "129.93", None)),
    ("3.3.2", "small", "nominal", 2, ("-29.056", "-29.056"), ("129.33", "129.33")),
    ("3.4.4", "large", "nominal", 3, ("-3.1345", "-3.1345", "-1664.5"), ("17.46", "17.46", None)),
    ("3.4.4", "large", "nominal", 2, ("-3.1305", "-3.1305"), ("17.45", "17.45")),
    ("4.1", "large", "damped", 2, ("-9.3376", "-33.658"), (None, None)),
    ("4.1.1", "large", "damped", 3, ("-9.3329", "-33.72", "-1664.4"), (None, None, None)),
    ("4.2.1", "large", "c0", 3, ("0", "-6.2692", "-1664.5"), (None, None, None)),
    ("5.1", "small", "c0", 3, ("0", "-58.669", "-1650.9"), (None, None, None)),
)

# The simplified (2nd-order) models in the form K/(T^2 p^2 + 2 T xi p + 1): mirror -> (section,
# {T s, xi, omega rad/s, resonance wR rad/s, resonance fR Hz}).
SECOND_ORDER_FIGURES: dict[str, tuple[str, dict[str, str]]] = {
    "small": ("3.3.2", {"T": "0.0075439", "xi": "0.2192", "omega": "132.56", "wR": "126.03", "fR": "20.058"}),
    "large": ("3.4.3", {"T": "0.056408", "xi": "0.17658", "omega": "17.728", "wR": "17.166", "fR": "2.7321"}),
}


# Transfer functions phi(p)/u(p) = K / (a0 p^n + ... ) as printed:
# (section, mirror, design, order, K, (a0, a1, ...)). The denominator's lowest non-zero
# coefficient is normalised to 1 and not printed (for c = 0 the constant term is 0, so the p
# coefficient is the normalised one, section 4.2.1); the simplified model of 4.1 is printed
# without its denominator.
TRANSFER_FUNCTIONS: tuple[tuple[str, str, str, int, str, tuple[str, ...]], ...] = (
    ("3.3", "small", "nominal", 3, "0.0030678", ("3.4146e-8", "5.8374e-5", "0.0039072")),
    ("3.3.1", "small", "nominal", 2, "0.0030678", ("5.6911e-5", "0.0033072")),
    ("3.4.2", "large", "nominal", 3, "0.0245", ("1.9091e-6", "0.00319", "0.0205")),
    ("3.4.3", "large", "nominal", 2, "0.0245", ("0.003182", "0.01992")),
    ("4.1", "large", "damped", 2, "0.0245", ()),
    ("4.2.1", "large", "c0", 3, "1.23", ("9.5832e-5", "0.16011")),
)

# Section 3.4.4: |W(j omega)| at the driving frequency (rad/V) and the steady amplitude under a
# 5 V sinusoid (deg). mirror -> (frequency Hz, |W| of the linear model, |W| of the simplified
# model or None when not printed, amplitude). The small mirror's figures are printed once,
# "in the same manner" as the large mirror's linear-model ones.
BODE_AMPLITUDES: dict[str, tuple[float, str, str | None, str]] = {
    "large": (2.5, "0.064444", "0.064544", "18.5"),
    "small": (20.0, "0.00717", None, "2.05"),
}

class PositioningTable(NamedTuple):
    """One printed near time-optimal solution: from the zero state to ``[target, 0(, 0)]``
    with ``|u| <= u0_v``, the first interval at ``+u0``; interval lengths and total in s."""

    label: str  # the table and, where a table has two, the model order
    section: str
    mirror: str
    design: str
    order: int
    u0_v: float
    target_deg: float
    intervals: tuple[str, ...]
    total: str


POSITIONING_TABLES: tuple[PositioningTable, ...] = (
    PositioningTable("Table 3, 2nd order", "4.1.1", "large", "damped", 2, 10.0, 8.35, ("0.12713", "0.00652"), "0.13365"),
    PositioningTable("Table 3, 3rd order", "4.1.1", "large", "damped", 3, 10.0, 8.35, ("0.12715", "0.00685", "0.00042"), "0.13441"),
    PositioningTable("Table 4, 2nd order", "4.1.1", "large", "damped", 2, 20.0, 8.35, ("0.061457", "0.010919"), "0.072377"),
    PositioningTable("Table 4, 3rd order", "4.1.1", "large", "damped", 3, 20.0, 8.35, ("0.061453", "0.011276", "0.000417"), "0.073145"),
    PositioningTable("Table 5", "4.2.2", "large", "c0", 3, 10.0, 8.35, ("0.04967", "0.038238", "0.00041643"), "0.088324"),
    PositioningTable("Table 6", "4.2.2", "large", "c0", 3, 20.0, 8.35, ("0.033801", "0.028293", "0.00041642"), "0.062511"),
    PositioningTable("Table 7", "5.1.1", "small", "c0", 3, 10.0, 3.57, ("0.014428", "0.008131", "0.000420"), "0.022978"),
    PositioningTable("Table 8", "5.1.1", "small", "c0", 3, 20.0, 3.57, ("0.009388", "0.006449", "0.000420"), "0.016257"),
)

# Section 4.1.1's text prints Table 3's 3rd-order solution with more digits than the table
# (0.00685 and 0.00042 s there).
TABLE_3_TEXT_INTERVALS: tuple[str, ...] = ("0.12715", "0.006846", "0.000417")


# Section 3.5: the large mirror's final angle under a held step above the break-away voltage,
# phi(inf) = 2.2026 u0 (deg/V).
STICK_SLIP_STEADY_GAIN_DEG_PER_V = "2.2026"

# Section 5.1.2.1: the small mirror's 1 ms loop on the linear plant settles into oscillations
# "around 0.5 deg" on the angle and, u0 (V) -> "50 and 100 deg/s" on the velocity.
SMALL_MIRROR_OSCILLATION_DEG = "0.5"
SMALL_MIRROR_OSCILLATION_VELOCITY_DEG_S: dict[float, str] = {10.0: "50", 20.0: "100"}

# Sections 6 and 8: "the transition time to steady tracking is less than 0.2 s" at u0 = 20 V.
TRANSITION_TIME_BOUND_S = "0.2"


# Section 4.2.3.2: the large mirror's loop (c0, friction, sine 8.35 deg 2.5 Hz) sampled three
# ways. u0 (V) -> (bound on max |dual 4/1 ms - 1 ms|, max |dual - 4 ms|, bound on |dual - 4 ms|
# in the steady sliding mode), deg.
LARGE_MIRROR_TRACKING: dict[float, tuple[str, str, str]] = {
    10.0: ("0.46", "0.57", "0.46"),
    20.0: ("0.35", "1.24", "0.42"),
}


# Section 5.1.2.2: the small mirror's tracking "accuracy" (deg), u0 = 20 V, sine 3.57 deg 20 Hz.
# label -> (control period s, demand sample period s, friction, printed accuracy). Only the
# dual-rate system samples its demand at 4 ms; the others at their control period.
SMALL_MIRROR_ACCURACY: tuple[tuple[str, float, float, bool, str], ...] = (
    ("0.1 ms, linear", CONTROL_0_1MS_S, CONTROL_0_1MS_S, False, "0.0217"),
    ("1 ms, linear", CONTROL_1MS_S, CONTROL_1MS_S, False, "0.1181"),
    ("1 ms, with friction", CONTROL_1MS_S, CONTROL_1MS_S, True, "0.0775"),
    ("dual rate 4/1 ms, with friction", CONTROL_1MS_S, DEMAND_HOLD_S, True, "0.1759"),
)

# Section 7.2: the positive phase shifts (deg) of the 0.1 ms loops (demand held 4 ms, u0 = 20 V).
PHASE_LEADS_7_2: dict[str, str] = {"large": "9.58", "small": "49.11"}
