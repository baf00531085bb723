alc_msgs/msg/LateralControl
std_msgs/Header header
float64 steering_wheel_angle_cmd_rad
float64 accel_cmd_mps2
bool engaged
================================================================================
MSG: std_msgs/Header
uint32 seq
time stamp
string frame_id
