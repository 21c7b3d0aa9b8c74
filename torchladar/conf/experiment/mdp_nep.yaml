# @package _global_
# Thesis table 5-7 / fig. 5-27 (section 5.6): minimum detectable power against the NEP,
# 2.4, 12, 24, 120 and 240 pA/sqrt(Hz) (= W/sqrt(Hz) x 1e-12 at resp = 1 A/W), section-5.3
# parameters otherwise. Pd 0.9 at Pfa 1e-4, one pulse, both receivers, baseband fidelity.
defaults:
  - override /system: thesis_simulation
experiment:
  name: mdp_nep
  receivers: [envelope, iq]
  neps_w_rthz: [2.4e-12, 1.2e-11, 2.4e-11, 1.2e-10, 2.4e-10]
  search_dbm: [-105.0, -40.0]
  pd_target: 0.9
  trials_per_point: 64
sim:
  fidelity: baseband
  pulses: 1
