# Profile R (physically consistent: m = rho V, Stokes drag in water with beta0 = 3 and C_d(Re), a 0.75 T
# magnet, forces about 100x Profile P) with Kelvin-Voigt contact, the Monte Carlo reference and Table 1
# perturbations (MagNav-ProfileR-v0). Reward scales and limits follow the force scale.
profile: R
scenario: mc
plant:
  contact:
    model: kelvin_voigt
