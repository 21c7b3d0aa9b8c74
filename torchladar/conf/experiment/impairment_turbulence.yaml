# @package _global_
# Turbulence (thesis 2.2.2): heterodyne mixing efficiency [1 + (D/r0)^(5/3)]^(-6/5) (Fried 1967)
# against D/r0, its link-budget SNR, and the 600 km scene's simulated output SNR, Pd and range
# error (I/Q receiver, beat level, link-budget power).
#   python -m torchladar experiment=impairment_turbulence
experiment:
  name: impairments
  impairment: turbulence
  d_over_r0: [0.0, 0.3, 1.0, 2.0, 3.0, 5.0, 10.0]
  trials_per_point: 256
