alc_msgs/msg/GroundTruth
std_msgs/Header header
float64 lateral_offset_from_center_m
float64 heading_error_rad
float64 lane_width_m
bool attack_active
================================================================================
MSG: std_msgs/Header
uint32 seq
time stamp
string frame_id
