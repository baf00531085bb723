alc_msgs/msg/LateralControl
std_msgs/Header header
float64 steering_wheel_angle_cmd_rad
float64 accel_cmd_mps2
bool engaged
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
