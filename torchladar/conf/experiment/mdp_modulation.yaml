# @package _global_
# Thesis table 5-6 / fig. 5-26 (section 5.5): minimum detectable power against the modulation
# index (section-5.3 parameters: system=thesis_simulation). Pd 0.9 at a per-cell Pfa of 1e-4
# (receiver.detection_pfa), one pulse, both receivers, baseband fidelity (checked against
# passband at a = 0.9). 64 trials per grid power.
defaults:
  - override /system: thesis_simulation
experiment:
  name: mdp_modulation
  receivers: [envelope, iq]
  modulation_indices: [0.3, 0.45, 0.6, 0.75, 0.9, 1.0]
  search_dbm: [-105.0, -40.0]
  pd_target: 0.9
  trials_per_point: 64
sim:
  fidelity: baseband
  pulses: 1
