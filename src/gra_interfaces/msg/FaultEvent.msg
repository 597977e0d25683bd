# One handled InjectFault request, accepted or refused, as published on /gra/faults/events.
# Every request produces exactly one event, so a recorded run documents all fault commands.

uint32 seq                       # running count of requests handled by this fault node, from 1
builtin_interfaces/Time stamp    # node clock when the request was handled (sim time under /clock)
int64 step                       # lockstep index k current when it was handled (-1 before step 0)
float64 sim_time                 # simulated time (s) current when it was handled

# The request as received, unmodified (even when it was refused).
string surface
string kind
float64 value
float64 amplitude
float64 frequency
float64 start_time

# The answer sent back.
bool success
string message
float64 effective_time           # simulated time (s) the fault takes effect; NaN when refused
