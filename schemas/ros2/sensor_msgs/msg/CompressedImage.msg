std_msgs/Header header
# jpeg, png (optionally with a colour space prefix, e.g. "rgb8; jpeg compressed bgr8").
string format
uint8[] data
