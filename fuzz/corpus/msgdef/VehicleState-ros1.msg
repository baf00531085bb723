alc_msgs/msg/VehicleState
std_msgs/Header header
float64 speed_mps
float64 accel_mps2
float64 yaw_rate_rps
float64 steering_wheel_angle_rad
bool alc_engaged
================================================================================
MSG: std_msgs/Header
uint32 seq
time stamp
string frame_id
