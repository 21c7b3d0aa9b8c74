# Physically consistent link budget (the default). See docs/reproduction.md.
defaults:
  - schema
name: physical
aperture_constant: 1.0
near_field: true
solid_angle: cone
coherent_factor: 2.0
incoherent_shot_current_a: null
coherent_shot_current_a: null
electron_charge_c: null
