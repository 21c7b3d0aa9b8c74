# @package _global_
# A pulse longer than the processed window (system.processing_window_s < system.pulse_length_s;
# docs/physics.md, section 11): the straddle it buys back across the range window and the SNR and
# resolution it costs, the 40 us chirp processed over 40 (the whole pulse), 38, 30 and 20 us; the gate at
# 0, baseband (exact) (torchladar/experiments/excess_pulse.py).
#   python -m torchladar experiment=excess_pulse
defaults:
  - override /system: thesis_simulation
  - override /receiver: iq
experiment:
  name: excess_pulse
  windows_s: [40.0e-6, 38.0e-6, 30.0e-6, 20.0e-6]
  ranges_m: [10.0, 60.0, 120.0, 180.0, 240.0]
  trials_per_point: 1000
scene:
  gate_m: 0.0
  range_m: 240.0
  input_power_dbm: -85.0
sim:
  fidelity: baseband
  pulses: 1
