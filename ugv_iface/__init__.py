"""Ground vehicle interface: a path follower that drives by body-frame velocity commands
(forward speed + yaw rate) with smooth ramps, and the arm's pick and place geometry."""
