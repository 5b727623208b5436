# What the time-optimal controller of one mirror decided at one control instant.
# header.stamp: the control instant (simulated time); frame_id: the mirror.
std_msgs/Header header

int8 first_sign          # +1: first interval at the upper bound, -1: at the lower bound, 0: no plan
float64[] intervals      # lengths of the bang-bang intervals, at most the model order [s]
float64 total_time       # sum of the intervals: time to reach the target [s]
float64[] solved_from    # state the plan starts from: [phi rad, omega rad/s(, i A)]
bool predicted           # true: solved_from is the one-step prediction, false: the measurement
float64[] target         # target state of the plan: [phi rad, omega rad/s(, i A)]
float64 demand_angle     # the demand sample aimed at [rad]
float64 u_min            # lower control bound [V]
float64 u_max            # upper control bound [V]
float64 solve_time       # wall-clock time the solver took [s] (not deterministic)
float64 terminal_error   # largest component of |x(T) - target| of the plan [SI units of the state]
bool fallback            # true when the solver failed and the previous output rule was used
bool failed              # true when no plan could be made at this instant
uint32 rejected_inputs   # number of input messages rejected so far (non-finite or out of range)
