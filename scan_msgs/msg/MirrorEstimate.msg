# The estimator's estimate of one mirror's state (steady-state Kalman filter on the controller's model).
# header.stamp: the instant the estimate holds at (simulated time); frame_id: the mirror.
std_msgs/Header header

float64 angle                        # estimated angle phi [rad]
float64 velocity                     # estimated angular velocity omega [rad/s]
float64 current                      # estimated LAT current i [A] (2nd-order model: the quasi-static (u - Kb omega)/Rm)
float64 disturbance_torque           # estimated constant torque on the mirror [N m] (0 without the torque state)
float64 angle_variance               # error covariance diagonal: angle [rad^2]
float64 velocity_variance            # velocity [(rad/s)^2]
float64 current_variance             # current [A^2] (0 for a 2nd-order model)
float64 disturbance_torque_variance  # disturbance torque [(N m)^2] (0 without the torque state)
bool measurement_used                # false: prediction only (no valid angle measured)
