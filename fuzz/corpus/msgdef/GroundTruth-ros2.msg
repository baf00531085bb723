alc_msgs/msg/GroundTruth
std_msgs/Header header
float64 lateral_offset_from_center_m
float64 heading_error_rad
float64 lane_width_m
bool attack_active
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
