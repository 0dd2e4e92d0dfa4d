# Mock fault settings for a longer UAV endurance: the mock's battery drains 100 % in
# 20 minutes of flight; at half that rate it lasts 40.  mbzirc2020's zone plan keeps
# every UAV in the air for about 14 minutes, more than the 12 the default battery gives
# down to the configs' 40 % floor (the plan does not model battery swaps).
battery_drain_x: 0.5
