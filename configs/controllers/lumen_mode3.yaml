# lumen-mode3: the paper's mode 3 on the MagNav-Lumen path (controllers/lumen_modes.py LumenMode3).
# The along-track loop is the 1-D mode 3 (R_x with E6's feed-forward, R_Fx, the inverse problem over offset
# and tilt with the load target N* as a constraint) with the gains of the 1-D preset named by `along`, read
# from that file: along the path tangent the 2-D plant is the 1-D one (the straight-lumen reduction,
# docs/model.md §7.11), so those gains carry over. The keys below have no 1-D counterpart: the cross-track
# loop, the yaw choice at an episode start and the phase tolerances (set by hand, not tuned on the trials of
# docs/lumen_baselines.md). Forces are Profile P values; the controller multiplies them by the force scale.
controller: lumen-mode3
along: mode3
k_cross: 1.0e-4      # N/m: lateral force command per metre of cross-track error, F_n* = -k_cross d
f_cross_max: 1.5e-7  # N: saturation of F_n*
offset_max: 4.0e-3   # m: largest offset of the magnet across the path from the MO
turn_scale: 0.349    # rad (20 deg): the route's turn ahead that starts psi* a quarter turn from its side
yaw_tol: 0.1         # rad: ALIGN ends with the yaw within this of psi*
tilt_tol: 0.05       # rad: ALIGN needs the magnet this flat; TILT ends within this of the working tilt
