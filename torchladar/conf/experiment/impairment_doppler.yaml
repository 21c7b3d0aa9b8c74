# @package _global_
# Doppler (eq. 2-5): the I/Q receiver's range offset c*f_D/(2k) and the envelope's none, and the
# coherent-integration loss of the pulse-to-pulse Doppler phase, against line-of-sight velocity
# (noise-free, beat level; a baseband cross-check).
#   python -m torchladar experiment=impairment_doppler
experiment:
  name: impairments
  impairment: doppler
  velocities_m_s: [-1.0e-2, -3.0e-3, -1.0e-3, -3.0e-4, -1.0e-4, 0.0, 1.0e-4, 3.0e-4, 1.0e-3, 3.0e-3, 1.0e-2]
