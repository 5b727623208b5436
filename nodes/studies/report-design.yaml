# The report's design space, on section 6's scanner: both mirrors track section 6's demands
# (large 8.35 deg cos 2.5 Hz, small -3.57 deg sin 20 Hz, no phase shift) with the zero pivot
# stiffness (c = 0) design, for u0 x control timing x friction. The four control timings are the
# report's four systems: the whole loop at 4 ms (4.2.3.2, 5.1.2.2, section 6's large mirror), the
# whole loop at 1 ms (5.1.2.2), dual rate, demand every 4 ms and control every 1 ms (5.1.2.2,
# section 6's small mirror), and control every 0.1 ms with the demand every 4 ms (section 7.2).
# 'with' friction is the report's T_C = 0.1 N m (model-facts), 'without' the linear plants.
description: "u0 {10, 20} V x control {4 ms, 1 ms, dual 4/1 ms, 0.1 ms} x friction on/off, section 6's demands (sections 5.1.2, 6, 7)"
base: section6
duration_s: 2.0
grid:
  u0:
    "10 V": {large_controller.u0_v: 10.0, small_controller.u0_v: 10.0}
    "20 V": {large_controller.u0_v: 20.0, small_controller.u0_v: 20.0}
  control:
    "4 ms":
      demand_generator.sample_period_s: 0.004
      large_controller.control_period_s: 0.004
      small_controller.control_period_s: 0.004
      large_plant.period_s: 0.004
      small_plant.period_s: 0.004
    "1 ms":
      demand_generator.sample_period_s: 0.001
      large_controller.control_period_s: 0.001
      small_controller.control_period_s: 0.001
      large_plant.period_s: 0.001
      small_plant.period_s: 0.001
    "dual 4/1 ms":
      demand_generator.sample_period_s: 0.004
      large_controller.control_period_s: 0.001
      small_controller.control_period_s: 0.001
      large_plant.period_s: 0.001
      small_plant.period_s: 0.001
    "0.1 ms":
      demand_generator.sample_period_s: 0.004
      large_controller.control_period_s: 0.0001
      small_controller.control_period_s: 0.0001
      large_plant.period_s: 0.0001
      small_plant.period_s: 0.0001
  friction:
    "with": {large_plant.friction_tc_nm: 0.1, small_plant.friction_tc_nm: 0.1}
    "without": {large_plant.friction_tc_nm: 0.0, small_plant.friction_tc_nm: 0.0}
metrics:
  - scan.steady.rms_m
  - mirrors.small.peak_excess_deg
  - mirrors.small.lag_removed_error.max_deg
  - mirrors.large.lag_removed_error.max_deg
  - mirrors.small.phase_lag_deg
  - mirrors.large.phase_lag_deg
report:
  - section: "5.1.2.2"
    claim: "Small mirror at 0.1 ms, linear model: with u0 = 10 V the loop does not manage to track the 20 Hz sinusoid; with u0 = 20 V it tracks very well."
    metric: mirrors.small.lag_removed_error.max_deg
    where: {control: "0.1 ms", friction: "without"}
  - section: "5.1.2.2"
    claim: "Small mirror, u0 = 20 V, 0.1 ms, linear model: accuracy 0.0217 deg (the report's 0.1 ms loop may also sample the demand every 0.1 ms; this one samples it every 4 ms, as section 7.2)."
    printed: 0.0217
    metric: mirrors.small.peak_excess_deg
    where: {u0: "20 V", control: "0.1 ms", friction: "without"}
  - section: "5.1.2.2"
    claim: "Small mirror, u0 = 20 V, 1 ms, linear model: accuracy 0.1181 deg."
    printed: 0.1181
    metric: mirrors.small.peak_excess_deg
    where: {u0: "20 V", control: "1 ms", friction: "without"}
  - section: "5.1.2.2"
    claim: "Small mirror, u0 = 20 V, 1 ms, with Coulomb friction: accuracy 0.0775 deg."
    printed: 0.0775
    metric: mirrors.small.peak_excess_deg
    where: {u0: "20 V", control: "1 ms", friction: "with"}
  - section: "5.1.2.2"
    claim: "Small mirror at 4 ms: poor tracking, output samples more than 2 deg away from the demand amplitude."
    metric: mirrors.small.peak_excess_deg
    where: {u0: "20 V", control: "4 ms"}
  - section: "5.1.2.2, 5.1.3"
    claim: "Small mirror, u0 = 20 V, dual rate 4/1 ms, with friction: manages the tracking well, accuracy 0.1759 deg."
    printed: 0.1759
    metric: mirrors.small.peak_excess_deg
    where: {u0: "20 V", control: "dual 4/1 ms", friction: "with"}
  - section: "5.1.3"
    claim: "4 ms is insufficient for the small mirror with friction; at 1 ms or less the tracking is much better."
    metric: mirrors.small.lag_removed_error.max_deg
    where: {u0: "20 V", friction: "with"}
  - section: "4.3, 7.2"
    claim: "Large mirror (c = 0): good tracking already at 4 ms and u0 = 10 V; 4 ms is a compromise for the large mirror."
    metric: mirrors.large.lag_removed_error.max_deg
    where: {control: "4 ms", friction: "with"}
  - section: "6, 8"
    claim: "Section 6's scanner (large 4 ms, small dual 4/1 ms, 20 V): transition to steady tracking in less than 0.2 s."
    metric: mirrors.small.time_to_steady_s
    where: {u0: "20 V", friction: "with"}
  - section: "7.1, 7.2"
    claim: "The outputs lag the demand; a positive phase shift equal to the lag synchronises them. At 0.1 ms control the report shifts the large mirror's demand by 9.58 deg."
    printed: 9.58
    metric: mirrors.large.phase_lag_vs_demand_deg
    where: {u0: "20 V", control: "0.1 ms", friction: "with"}
  - section: "7.1, 7.2"
    claim: "... and the small mirror's by 49.11 deg."
    printed: 49.11
    metric: mirrors.small.phase_lag_vs_demand_deg
    where: {u0: "20 V", control: "0.1 ms", friction: "with"}
  - section: "7.2"
    claim: "Raising the control rate (the demand kept at 4 ms) improves the scan picture; at 0.1 ms the tracking is almost ideal (here without the phase shifts, which section 7.2 adds)."
    metric: scan.steady.rms_m
    where: {u0: "20 V", friction: "with"}
