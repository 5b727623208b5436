# The state of one mirror actuator, as the plant simulator integrated it.
# header.stamp: the instant the state holds at (simulated time); frame_id: the mirror.
std_msgs/Header header

float64 angle            # mechanical angle phi [rad]
float64 velocity         # angular velocity omega [rad/s]
float64 current          # LAT current i [A] (2nd-order model: the quasi-static (u - Kb omega)/Rm)
float64 voltage          # LAT voltage held over the step that ended at the stamp [V]
float64 friction_torque  # Coulomb friction torque acting on the mirror at the stamp [N m]
bool stuck               # true while static friction holds the mirror (velocity is then exactly 0)
