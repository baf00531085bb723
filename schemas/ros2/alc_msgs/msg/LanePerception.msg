# Lane perception output of one camera frame (DESIGN.md section 4).
# Ego frame (REP-103): x forward, y LEFT, z up; origin on the road plane below the camera. SI units.
std_msgs/Header header
# Camera frame counter.
uint64 frame_id
# Look-ahead distances of the points, m (OpenPilot: 192 points at x = 0..191 m).
float32[] x
# Predicted left lane line, right lane line and driving path, one point per x.
LaneLine left
LaneLine right
LaneLine path
