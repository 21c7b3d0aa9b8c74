# @package _global_
# Thesis tables 5-1 to 5-4 and figures 5-1 to 5-4 (section 5.2): thermal noise, shot noise,
# their sum, coherent and direct-detection signal power against the input power (-90 to +40 dBm)
# for LO powers of -20, -10, 0 and +10 dBm. Closed form (torchladar.budget); resp = 1 A/W,
# B = 800 MHz, NEP = 2.4e-11 W/sqrt(Hz) (system=thesis_simulation).
#   python -m torchladar experiment=noise_tables                        # physical (dBm)
#   python -m torchladar experiment=noise_tables experiment.thesis_units=true   # the printed numbers
defaults:
  - override /system: thesis_simulation
experiment:
  name: noise_tables
  input_powers_dbm: [-90.0, -80.0, -70.0, -60.0, -50.0, -40.0, -30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0, 40.0]
  lo_powers_w: [1.0e-5, 1.0e-4, 1.0e-3, 1.0e-2]
  thesis_units: false
