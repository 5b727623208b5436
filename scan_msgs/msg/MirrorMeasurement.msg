# What one mirror's sensors measured: the angle encoder and the current sensor.
# header.stamp: the instant the measurement is published (simulated time; a latency makes it
# the reading of an earlier state); frame_id: the mirror.
std_msgs/Header header

float64 angle            # measured angle phi [rad], noise added then rounded to the encoder's LSB
float64 current          # measured LAT current i [A] (0 when not valid)
bool angle_valid         # false: no reading (before the first one, or beyond the encoder's full scale)
bool current_valid       # false: no current sensor, or no reading yet
