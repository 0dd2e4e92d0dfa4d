# Per-agent config for uav3: the file a team edits on competition day.
id: uav3
type: uav
mavlink:
  url: udpout://127.0.0.1:14543   # how mortar reaches the vehicle (udpout/udpin/tcp/serial)
  system_id: 3
  component_id: 1
autopilot: px4                 # px4 (default) or ardupilot
motion:
  speed: 2.0                   # planning speed, m/s: durations are distance / speed
  v_max: 3.0                   # trajectory limits for the executive (ruckig)
  a_max: 2.5                   # m/s², and jerk: within a multicopter autopilot's defaults
  j_max: 5.0
  vz_max: 1.5
cruise_altitude: 7.4            # distinct per UAV: layers min_separation_m + 2 x 0.1 m (the
                                # executive's vertical tracking tolerance) apart
cost_per_s: 1.0
home: [4.0, -5.0, 0.0]
setpoint_rate_hz: 20
battery_min_pct: 40
timeouts:
  heartbeat_s: 3.0
  connect_s: 10.0
  command_s: 1.0
  command_retries: 3
  arm_s: 30.0
gripper:
  offset: [0.0, 0.0, -0.3]     # gripping point below the vehicle origin
  confirm: gripper_state       # gripper_state (vehicle reports grasp) or ack
# MAVLink 2 signing (docs/security.md), off here so the demo runs without keys. To sign:
# `mortar keys new --agents configs/agents`, `mortar keys provision --agents configs/agents`.
# signing:
#   key_file: keys/uav3.key      # relative to this file, mode 0600; or key_env: MORTAR_KEY_UAV3
#   required: true              # refuse unsigned messages from the vehicle (RADIO_STATUS excepted)
#   link_id: 0                  # this end's link id (distinct per ground link to the vehicle)
