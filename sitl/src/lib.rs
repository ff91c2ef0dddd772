//! wingman-sitl: a fleet of simulated fixed-wing UAVs that speak MAVLink 2.
