# @package _global_
# Receiver operating characteristics: Pd against Pfa of a threshold on the integrated range
# spectrum, simulated (I/Q receiver, beat level: exact for the linear receiver) beside Marcum's Q
# (a steady target) and Swerling I (speckle), at three bin SNRs (torchladar/experiments/roc.py).
#   python -m torchladar experiment=roc
defaults:
  - override /system: thesis_simulation
experiment:
  name: roc
  snrs_db: [3.0, 8.0, 13.0]
  targets: [none, speckle]
  pfas: [0.1, 0.03, 0.01, 0.003, 0.001, 0.0003, 0.0001, 0.00003, 0.00001]
  trials_per_point: 20000
receiver:
  detector: iq
sim:
  fidelity: beat
  pulses: 1
