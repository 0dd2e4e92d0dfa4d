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
bricks:           # MBZIRC 2020 defaults; only what differs is written (see the end)
  red: {cost_factor: 0.5}
  green: {cost_factor: 2.0}
  blue: {cost_factor: 2.5}
  orange: {cost_factor: 3.0}
piles:
  red:    {position: [-3.0, 6.0], heading_deg: 0}
  green:  {position: [5.0, 6.0], heading_deg: 0}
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

# Why the paper's findings follow from these numbers (F = α·Q/Q_max + β·(1 − D/D_ref)
# + γ·(1 − C/C_ref); checked against the exhaustive optimum):
# - A UAV costs 1.0/s, the UGV 0.5/s but it drives at 0.8 m/s against the UAVs' 2 m/s, and
#   every pickup waits for the previous one (PU(prev) enables GP(next)), so a UGV brick
#   stretches the makespan.  Red bricks are cheap to move (cost factor 0.5) and their pile
#   is close, green bricks are bulky (cost factor 2.0).
# - (0.5, 0.35, 0.15): points and makespan dominate: UAV bricks score more (red +100 %,
#   green +40 %) and finish sooner, so only the UAVs work, alternately, because the offset
#   chain lets one UAV fly to the pile while the other is placing.
# - (0.35, 0.15, 0.5): cost dominates: moving a green brick by UGV saves more cost
#   (≈ 20 units of 560) than the 0.8 points it loses are worth, so greens go to the UGV;
#   a red brick saves only ≈ 5 units, less than its extra point, so reds stay with UAVs.
# - (0, 0, 1): only cost counts, the UGV is cheaper for every red and green brick; blue
#   and orange bricks can only be placed by UAVs (orange by two at once).
