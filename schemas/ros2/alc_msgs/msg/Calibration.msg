# Whether the perception's camera calibration (its mounting angles) was established, like
# OpenPilot's liveCalibration. Perception made uncalibrated is not lane centering's evidence.
std_msgs/Header header
uint8 UNCALIBRATED=0
uint8 CALIBRATED=1
uint8 INVALID=2
uint8 RECALIBRATING=3
uint8 status
