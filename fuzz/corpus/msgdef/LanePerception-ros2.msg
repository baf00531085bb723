alc_msgs/msg/LanePerception
std_msgs/Header header
uint64 frame_id
float32[] x
alc_msgs/LaneLine left
alc_msgs/LaneLine right
alc_msgs/LaneLine path
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: alc_msgs/LaneLine
float32[] y
float32[] std
float32 prob
float32[] model_std
