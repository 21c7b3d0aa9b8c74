# No impairments: a deterministic return, an ideal laser, no Doppler (the thesis's scene).
# Switch one on with an override, e.g. impairments.target=speckle, impairments.laser_linewidth_hz=5e3,
# impairments.target_velocity_m_s=0.01 (turbulence: scene.fried_parameter_m=0.1). See docs/physics.md.
defaults:
  - schema
name: none
target: none
rician_k: 1.0
speckle_correlation: 0.0
laser_linewidth_hz: 0.0
phase_noise_grid: 4096
target_velocity_m_s: 0.0
platform_velocity_m_s: 0.0
