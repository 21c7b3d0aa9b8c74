# @package _global_
# A scanning range imager (torchladar/experiments/scan.py): a 64 x 64 raster over the built-in 3-D
# scene (sloped ground, a building, trees; torchladar/terrain.py), each pixel a trial of one batch,
# its footprint's scatterers summed with random phases; OS-CFAR (robust to the other returns in its
# training cells) on a twice-oversampled spectrum gives each pixel's returns. Range and intensity
# images, error and canopy-height maps, LAS and PLY point
# clouds. The I/Q receiver (beat, exact for it) with a 4 us chirp of the thesis's 260 MHz (0.58 m
# cells, a 25 m range window); scene.input_power_dbm: the power of a whole footprint of
# reflectivity scene.reflectivity.
#   python -m torchladar experiment=scan
#   python -m torchladar experiment=scan experiment.height_map=heights.npy experiment.extent_m=100
defaults:
  - override /system: thesis_simulation
  - override /receiver: iq
experiment:
  name: scan
  scan_pixels: 64
  footprint_samples: 16
  height_map: null
  extent_m: null
system:
  pulse_length_s: 4.0e-06
  pri_s: 1.0e-05
scene:
  input_power_dbm: -60.0
  gate_m: 599990.0  # the scan opens its own gate, 3 cells short of the nearest scatterer
receiver:
  cfar:
    method: os  # the ordered statistic: a strong canopy return in the training cells does not mask the ground's
    guard: 4
    oversample: 2
sim:
  fidelity: auto
  pulses: 1
