# The command sent by the lane centering controller.
std_msgs/Header header
float64 steering_wheel_angle_cmd_rad
float64 accel_cmd_mps2
bool engaged
