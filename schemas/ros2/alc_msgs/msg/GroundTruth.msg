# Simulator ground truth for the ego.
std_msgs/Header header
# True signed offset of the ego from its lane centre, m, +left.
float64 lateral_offset_from_center_m
# Ego heading minus lane heading, rad, +left.
float64 heading_error_rad
float64 lane_width_m
# True exactly while the attack affects the perception.
bool attack_active
