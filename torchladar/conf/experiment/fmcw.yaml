# @package _global_
# FMCW (system.waveform = fmcw: the sweeps back to back, docs/physics.md, section 10) beside the thesis's
# pulsed stretch mode at equal average power: output SNR over one dwell of 4 pulses (400 us, 10 sweeps),
# range resolution, unambiguous range, window depth, the previous sweep's tail and a triangle's Doppler.
# A gate at the transmitter (the reference is the transmitted sweep), a target at 150 m; the beat level
# (exact for the I/Q receiver and a sawtooth) (torchladar/experiments/fmcw.py).
#   python -m torchladar experiment=fmcw
defaults:
  - override /system: thesis_simulation
  - override /receiver: iq
experiment:
  name: fmcw
  input_powers_dbm: [-105.0, -100.0, -95.0, -90.0]
  velocities_m_s: [-1.0]
  trials_per_point: 512
scene:
  gate_m: 0.0
  range_m: 150.0
sim:
  fidelity: beat
  pulses: 4
