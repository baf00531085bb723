# A logged planner output, like OpenPilot's PathPlan.
# Polynomials are cubic in x (m), highest power first: [c3, c2, c1, c0]; y in m, +left.
std_msgs/Header header
# Desired path.
float64[4] d_poly
# Left and right lane polynomials (camera offset applied) and the predicted path.
float64[4] l_poly
float64[4] r_poly
float64[4] p_poly
# Lane line probabilities as the perception gave them (OpenPilot PathPlan lProb, rProb).
float64 l_prob
float64 r_prob
float64 lane_width_m
# lr_prob = l + r - l*r: the frame's perception confidence.
float64 confidence
float64 steering_wheel_angle_cmd_rad
# The planner's lane-change state (OpenPilot laneChangeState): pre_lane_change is only the
# blinker; the change runs from starting to the end of finishing. Logs written before these
# fields read off/none.
uint8 LANE_CHANGE_OFF=0
uint8 LANE_CHANGE_PRE=1
uint8 LANE_CHANGE_STARTING=2
uint8 LANE_CHANGE_FINISHING=3
uint8 lane_change_state
uint8 LANE_CHANGE_NONE=0
uint8 LANE_CHANGE_LEFT=1
uint8 LANE_CHANGE_RIGHT=2
uint8 lane_change_direction
