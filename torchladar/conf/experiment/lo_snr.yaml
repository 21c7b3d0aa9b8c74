# @package _global_
# Thesis figure 5-5 (section 5.2): photodetector output SNR against optical LO power for a
# -90 dBm return and B = 800 MHz (eq. 3-19, closed form; resp = 1 A/W, NEP = 2.4e-11 W/sqrt(Hz)).
# Both conventions are plotted; experiment.thesis_units=true reports the thesis's as `curve`.
defaults:
  - override /system: thesis_simulation
experiment:
  name: lo_snr
  input_powers_dbm: [-90.0]
  lo_powers_w: [1.0e-6, 1.0e-5, 1.0e-4, 1.0e-3, 1.0e-2, 1.0e-1]
  thesis_units: false
