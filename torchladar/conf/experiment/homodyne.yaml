# @package _global_
# Homodyne detection with a 90-degree optical hybrid (system.if_offset_hz = 0; docs/physics.md,
# section 8) beside the heterodyne I/Q receiver at the same LO power: the output SNR against received
# power, the budget level (closed form) and the baseband level simulated (exact for both), at the
# section-5.3 LO power (0.5 mW, thermal-limited) and at 20 mW (near the shot-noise limit)
# (torchladar/experiments/homodyne.py).
#   python -m torchladar experiment=homodyne
defaults:
  - override /system: thesis_simulation
  - override /receiver: iq
experiment:
  name: homodyne
  input_powers_dbm: [-95.0, -90.0, -85.0, -80.0, -75.0, -70.0]
  lo_powers_w: [5.0e-4, 2.0e-2]
  trials_per_point: 256
sim:
  fidelity: baseband
  pulses: 1
