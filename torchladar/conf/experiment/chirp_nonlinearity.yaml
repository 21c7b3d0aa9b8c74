# @package _global_
# Chirp nonlinearity (docs/physics.md, section 6): the noise-free range spectrum of the linear
# chirp, of a chirp with a quadratic frequency bow of 100 kHz peak (an ideal linear reference) and
# of the same chirp dechirped against a reference carrying the same error (the reference-chirp
# correction); peak sidelobe level and -3 dB width (torchladar/experiments/chirp_nonlinearity.py).
#   python -m torchladar experiment=chirp_nonlinearity
defaults:
  - override /system: thesis_simulation
experiment:
  name: chirp_nonlinearity
  receivers: [iq, envelope]
system:
  chirp_nonlinearity_model: polynomial
  chirp_nonlinearity_hz: 100e3  # 0.04 % of the 260 MHz sweep
  chirp_nonlinearity_order: 2
scene:
  input_power_dbm: -90.0
sim:
  fidelity: baseband
  pulses: 1
  trials: 1
