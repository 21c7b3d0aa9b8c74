# @package _global_
# Target models (thesis eqs. 2-2 to 2-4, 2-8, 2-9): image SNR against CNR for glint and speckle,
# Pd against SNR beside Swerling 0 / I, the Rayleigh amplitude, and the 600 km scene's range error
# per target model (I/Q receiver, beat level: exact for the linear receiver). See docs/physics.md.
#   python -m torchladar experiment=impairment_speckle
experiment:
  name: impairments
  impairment: speckle
  snrs_db: [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0]
  trials_per_point: 1000
