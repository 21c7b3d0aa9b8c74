# The parameters of the thesis's receiver simulation (section 5.3): responsivity 1 A/W,
# P_LO = 0.5 mW, modulation index 0.9; everything else as chapter 3.
defaults:
  - thesis_link_budget
  - _self_
name: thesis_simulation
responsivity_a_w: 1.0
lo_power_w: 0.5e-3
modulation_index: 0.9
