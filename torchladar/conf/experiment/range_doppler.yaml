# @package _global_
# Range-Doppler maps of a moving target: the DFT across pulses of the per-pulse range spectra
# (I/Q receiver, beat level), the Doppler estimate against the truth, and the aliasing beyond
# the unambiguous range rate lambda/(4*PRI), and the 2-D CFAR on the map: its detections and their
# velocity RMSE against the Cramer-Rao bound (torchladar/experiments/range_doppler.py).
#   python -m torchladar experiment=range_doppler
defaults:
  - override /system: thesis_simulation
experiment:
  name: range_doppler
  velocities_m_s: [0.0, 0.001, -0.002, 0.005]
  trials_per_point: 64
scene:
  input_power_dbm: -95.0
receiver:
  detector: iq
sim:
  fidelity: beat
  pulses: 64
