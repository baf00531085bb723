alc_msgs/msg/LanePlan
std_msgs/Header header
float64[4] d_poly
float64[4] l_poly
float64[4] r_poly
float64[4] p_poly
float64 l_prob
float64 r_prob
float64 lane_width_m
float64 confidence
float64 steering_wheel_angle_cmd_rad
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
