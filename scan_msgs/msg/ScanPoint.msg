# Where the laser beam meets the vertical plane in front of the aircraft.
# header.stamp: the instant of the mirror angles (simulated time); frame_id: "scan_plane".
std_msgs/Header header

float64 x                # horizontal position in the vertical plane [m]
float64 y                # vertical position in the vertical plane [m]
float64 range            # range of the plane from the large mirror's axis [m]
float64 large_angle      # large (horizontal-scan) mirror angle [rad]
float64 small_angle      # small (vertical-scan) mirror angle [rad]
