# An extended Lambertian target (reflectivity 0.5) at 600 km, the range gate 100 m short of it
# (beat frequency 4.3 MHz, inside the 10.7 MHz range window). Power from the link budget.
defaults:
  - schema
name: thesis_600km
range_m: 600.0e3
gate_m: 599.9e3
reflectivity: 0.5
extinction_per_m: 0.0
input_power_dbm: null
phase_rad: 0.0
