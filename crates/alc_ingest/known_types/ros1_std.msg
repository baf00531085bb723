# Fallback ROS 1 definitions, used only when a bag's connection lacks a dependency.
================================================================================
MSG: std_msgs/Header
uint32 seq
time stamp
string frame_id
