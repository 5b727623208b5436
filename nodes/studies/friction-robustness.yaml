# How robust is section 7.2's design (0.1 ms control, demand every 4 ms, u0 = 20 V, phase leads
# 9.58 / 49.11 deg, controllers on the nominal c = 0 models) when the real actuators differ from
# the models the controllers use: the Coulomb friction of each mirror anywhere between 0.05 and
# 0.2 N m (issue 10; the report's runs pin it at 0.1 N m), and each mirror's inertia up to 10 %
# off its nominal value. The four parameters are drawn independently for every sample.
description: "Monte Carlo over T_C (0.05-0.2 N m) and the inertia (+/- 10 %) of both mirrors, section 7.2's design"
base: section7.2
duration_s: 2.0
monte_carlo:
  samples: 200
  seed: 20261215
  params:
    large_plant.friction_tc_nm: {uniform: [0.05, 0.2]}
    small_plant.friction_tc_nm: {uniform: [0.05, 0.2]}
    large_plant.inertia_kg_m2: {uniform: [0.9, 1.1], relative: true}
    small_plant.inertia_kg_m2: {uniform: [0.9, 1.1], relative: true}
metrics:
  - scan.steady.rms_m
  - scan.steady.max_m
  - mirrors.large.phase_lag_deg
  - mirrors.small.phase_lag_deg
  - mirrors.large.lag_removed_error.max_deg
  - mirrors.small.lag_removed_error.max_deg
  - mirrors.small.peak_excess_deg
