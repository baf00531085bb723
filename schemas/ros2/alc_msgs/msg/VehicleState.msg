# Ego vehicle state. SI units, angles in radians (+left).
std_msgs/Header header
float64 speed_mps
float64 accel_mps2
float64 yaw_rate_rps
float64 steering_wheel_angle_rad
bool alc_engaged
# The driver is steering (OpenPilot carState.steeringPressed): an override, or the nudge that
# confirms a lane change. Logs written before this field read false.
bool driver_override
