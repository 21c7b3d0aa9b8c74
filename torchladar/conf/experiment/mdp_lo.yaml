# @package _global_
# Thesis table 5-8 / fig. 5-28 (section 5.7): minimum detectable power against the LO power,
# 0.05, 0.5 and 5 mW, section-5.3 parameters otherwise. Pd 0.9 at Pfa 1e-4, one pulse, both
# receivers, baseband fidelity (checked against passband at 0.5 mW).
defaults:
  - override /system: thesis_simulation
experiment:
  name: mdp_lo
  receivers: [envelope, iq]
  lo_powers_w: [5.0e-5, 5.0e-4, 5.0e-3]
  search_dbm: [-105.0, -40.0]
  pd_target: 0.9
  trials_per_point: 64
sim:
  fidelity: baseband
  pulses: 1
