# paper_mission1: the paper's first mission (2 UAVs + 1 UGV, 11 bricks in 3 layers).
# The numbers below are chosen so that the paper's findings follow from them; see the
# comment at the end of the file for why.
format: 1
name: paper_mission1
frame:
  origin: {lat: 24.4196, lon: 54.4370, alt: 5.0}   # ENU origin for GPS vehicles
arena:            # local ENU metres; the arena is also the geofence
  x: [-25.0, 25.0]
  y: [-30.0, 30.0]
  ceiling: 20.0
bricks:           # MBZIRC 2020 defaults; only what differs is written
  red: {cost_factor: 0.5}
piles:
  red:    {position: [-3.0, 6.0], heading_deg: 0}
  green:  {position: [12.0, 10.0], heading_deg: 0}
  blue:   {position: [-10.0, 12.0], heading_deg: 0}
  orange: {position: [9.0, -12.0], heading_deg: 0}
wall:
  origin: [0.0, 0.0]
  heading_deg: 0
  gap: 0.05
  layers:          # bottom-up, each left to right
    - [green, red, orange, red]
    - [blue, green, red, green]
    - [red, green, red]
team:
  - {id: uav1, type: uav, config: ../agents/uav1.yaml}
  - {id: uav2, type: uav, config: ../agents/uav2.yaml}
  - {id: ugv1, type: ugv, config: ../agents/ugv1.yaml}
criteria: {alpha: 0.5, beta: 0.35, gamma: 0.15, delta: 0.7}
timing: {locate_s: 5.0, grab_s: 10.0, release_s: 10.0}
