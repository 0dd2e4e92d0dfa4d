# Per-agent config for ugv1, the ground vehicle with an arm.
id: ugv1
type: ugv
mavlink:
  url: udpout://127.0.0.1:14544
  system_id: 4
  component_id: 1
autopilot: px4
motion:
  speed: 0.8                   # planning speed, m/s
  v_max: 1.2
  a_max: 1.0                   # m/s², jerk, turn rate: a small wheeled UGV
  j_max: 2.0
  yaw_rate_max: 1.2            # rad/s
cost_per_s: 0.5
home: [-2.0, -2.0, 0.0]
home_yaw_deg: 0
setpoint_rate_hz: 20
battery_min_pct: 30
gripper:
  offset: [0.0, 0.0, 0.0]
  confirm: gripper_state
arm:
  reach_height: 0.6            # highest slot top the arm can place a brick at, m
  offset: [0.0, 1.0]           # where the arm holds a brick: 1 m to the vehicle's left
# MAVLink 2 signing (docs/security.md), off here so the demo runs without keys. To sign:
# `mortar keys new --agents configs/agents`, `mortar keys provision --agents configs/agents`.
# signing:
#   key_file: keys/ugv1.key      # relative to this file, mode 0600; or key_env: MORTAR_KEY_UGV1
#   required: true              # refuse unsigned messages from the vehicle (RADIO_STATUS excepted)
#   link_id: 0                  # this end's link id (distinct per ground link to the vehicle)
