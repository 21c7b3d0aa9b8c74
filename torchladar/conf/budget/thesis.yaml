# Reproduces the numbers printed in the thesis's chapter 3, with each of its slips made explicit:
#  - K_a = 0.61632 is the aperture constant for which eq. 3-4 (near field) gives G_t = 7.323e12;
#  - eq. 3-3 as written (G_t = 4 pi / theta^2), inconsistent with eq. 3-7's spot area;
#  - eq. 3-19's signal power resp^2 P_r P_lo (half the mean square of eq. 3-16's IF current);
#  - the stated shot-noise currents: 1 uA (direct detection) and 1 mA (coherent, where
#    resp*P_LO is 0.7 mA), and q rounded to 1.6e-19 C.
defaults:
  - schema
name: thesis
aperture_constant: 0.61632
near_field: true
solid_angle: theta_squared
coherent_factor: 1.0
incoherent_shot_current_a: 1.0e-6
coherent_shot_current_a: 1.0e-3
electron_charge_c: 1.6e-19
