"""Physical constants (CODATA 2018, exact SI values since the 2019 redefinition).

All quantities are in SI units. The thesis rounds the electron charge to 1.6e-19 C; the
link budget's ``thesis`` compatibility option uses that rounding, everything else uses
:data:`ELECTRON_CHARGE_C`.
"""

SPEED_OF_LIGHT_M_S: float = 299_792_458.0
"""c [m/s], exact."""

ELECTRON_CHARGE_C: float = 1.602_176_634e-19
"""q [C], exact."""

PLANCK_J_S: float = 6.626_070_15e-34
"""h [J s], exact."""

BOLTZMANN_J_K: float = 1.380_649e-23
"""k_B [J/K], exact."""

ROOM_TEMPERATURE_K: float = 290.0
"""T0 [K], the IEEE reference temperature for noise figures (the thesis's 'room temperature')."""
