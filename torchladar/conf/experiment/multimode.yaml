# @package _global_
# A multimode (large-core) receiver (docs/physics.md, section 9): Pd of a diffuse (speckle) target
# against the mean SNR per mode for M = 1, 2, 4, 8 modes detected each against its own LO and
# combined in power, simulated (beat level, exact for the I/Q receiver) beside the closed form
# (the budget level's, and Q(M, M*eta/(1 + SNR))); and the mean SNR that Pd = pd_target needs against
# M, speckle and glint (torchladar/experiments/multimode.py). One pulse, section-5.3 parameters.
#   python -m torchladar experiment=multimode
defaults:
  - override /system: thesis_simulation
  - override /receiver: iq
  - override /impairments: none
experiment:
  name: multimode
  receiver_modes: [1, 2, 4, 8]
  snrs_db: [0.0, 2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5, 20.0, 22.5]
  trials_per_point: 1000
  pd_target: 0.9
system:
  mode_combining: incoherent
scene:
  gate_m: 599900.2613553192  # the beat on bin 173's centre: 600 km - 173*c/(2B)
receiver:
  estimator: parabolic
impairments:
  target: speckle
sim:
  fidelity: beat
  pulses: 1
