# The paper's machining contour (docs/method.md section 7): P traces a 0.10 m circle parallel to
# the XY plane centred at (0, 0, 0.15) m in 10 s, the spindle axis tilted by atan2(0.555, 0.832)
# about Y and turned with the circle: R0 = Rot(Z, theta(t)) R_tilt.
type: paper_circle
reference: platform
radius: 0.10          # m
centre: [0.0, 0.0, 0.15]
duration: 10.0        # s
tilt_angle: 0.5882799191  # rad, atan2(0.555, 0.832)
