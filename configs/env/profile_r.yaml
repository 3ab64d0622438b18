# Profile R (physically consistent): m = rho V, Stokes drag in water with beta0 = 3, J = 0.75 T magnet.
# Forces are ~100x Profile P; reward scales and N_max follow the force scale automatically.
profile: R
scenario: mc
plant:
  contact:
    model: kelvin_voigt
