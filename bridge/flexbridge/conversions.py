"""Exact conversions between JSBSim's English units and the SI the daemon and the CSV use.

Every factor is exact by definition (the foot, the pound-force, standard gravity, the nautical
mile), as src/units.rs has them; none is a rounded figure.
"""

FT_M = 0.3048
LBF_N = 4.4482216152605
LBF_FT_N_M = LBF_N * FT_M
# A slug is a pound-force second squared per foot: exact, as src/units.rs has it.
SLUG_FT3_KG_M3 = LBF_N / FT_M / FT_M ** 3
G0_M_S2 = 9.80665
# JSBSim's Nz divides by standard gravity in its units.
G0_FT_S2 = G0_M_S2 / FT_M
NMI_M = 1852.0
