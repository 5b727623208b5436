# The voltage a controller commands for one mirror, held by the plant until the next command.
# header.stamp: the control instant it was computed at (simulated time); frame_id: the mirror.
std_msgs/Header header

float64 voltage        # LAT voltage [V]
bool saturated         # true when the voltage is at one of the controller's bounds
