# The paper's Sec. 3 / Table 4 reference x* = -30 mm sin(1.26 t), 12 s, under the Monte Carlo protocol
# (Table 1 perturbations), so that it can be tested over trials. Member of the training family 'sine'.
profile: P
scenario: sim
