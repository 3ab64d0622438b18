# A quarter-turn arc of radius 30 mm centred on (-40, 10) mm, 4 mm wide (metres throughout). The spline passes
# through the points; points every 7.5 degrees keep its curvature within 0.25 % of 1/R away from the ends (measured 0.21 %).
lumen:
  width: 4.0e-3
  centerline:
    - [-0.040000000, -0.020000000]
    - [-0.036084214, -0.019743346]
    - [-0.032235429, -0.018977775]
    - [-0.028519497, -0.017716386]
    - [-0.025000000, -0.015980762]
    - [-0.021737157, -0.013800600]
    - [-0.018786797, -0.011213203]
    - [-0.016199400, -0.008262843]
    - [-0.014019238, -0.005000000]
    - [-0.012283614, -0.001480503]
    - [-0.011022225, 0.002235429]
    - [-0.010256654, 0.006084214]
    - [-0.010000000, 0.010000000]
  target: main
