# The numerical example of thesis chapter 3 (sections 3.3-3.6): responsivity 0.7 A/W,
# P_LO = 1 mW, modulation index 1 (the value section 5.5 settles on).
defaults:
  - schema
name: thesis_link_budget
wavelength_m: 1319e-9
transmit_power_w: 10e-3
optical_amplifier_gain_db: 23.0
aperture_diameter_m: 1.0
system_efficiency: 0.3
chirp_start_hz: 100e6
chirp_bandwidth_hz: 260e6
pulse_length_s: 40e-6
pri_s: 100e-6
chirp_nonlinearity_model: none  # the thesis's chirp is linear (docs/physics.md, section 6)
chirp_nonlinearity_hz: 1e6
chirp_nonlinearity_order: 2
chirp_nonlinearity_period_s: 10e-6
reference_correction: false
modulation_index: 1.0
lo_power_w: 1e-3
if_offset_hz: 600e6
lo_rin_db_hz: null  # the thesis's LO has no intensity noise (docs/physics.md, section 5)
responsivity_a_w: 0.7
nep_w_rthz: 2.4e-11
dark_current_a: 1e-9
receiver_bandwidth_hz: 800e6
