# The demand for one mirror, sampled by the demand generator and held until the next sample.
# header.stamp: the sample instant (simulated time); header.frame_id: the mirror, "large" or "small".
std_msgs/Header header

float64 angle          # demanded mechanical angle [rad]
string waveform        # "sine", "cosine", "square" or "constant"
float64 amplitude      # signed amplitude of the waveform [rad]
float64 frequency      # waveform frequency [Hz]
float64 phase_shift    # phase lead added to the waveform's argument [rad]
float64 sample_period  # period at which the demand is sampled and held [s]
