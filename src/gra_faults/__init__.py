"""Actuator dynamics (lag, rate limit, saturation) and the actuator faults of Table 1."""
