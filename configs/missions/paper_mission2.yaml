# paper_mission2: the paper's second mission — 3 UAVs + 1 UGV, 20 bricks in 4 layers,
# two orange bricks, planned with the criteria of the paper's second scenario.
# With three UAVs the UAVs no longer keep the offset chain busy on their own at low cost,
# and the UGV is cheap: under (0.35, 0.15, 0.5) every agent takes part (the UGV takes
# green bricks of the lower layers, which its arm reaches; the top layer is out of reach).
format: 1
name: paper_mission2
frame:
  origin: {lat: 24.4196, lon: 54.4370, alt: 5.0}
arena:
  x: [-25.0, 25.0]
  y: [-30.0, 30.0]
  ceiling: 20.0
bricks:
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
  layers:
    - [red, green, orange, red, green, red]
    - [green, blue, red, orange]
    - [red, red, green, blue, red, red]
    - [green, red, green, red]
team:
  - {id: uav1, type: uav, config: ../agents/uav1.yaml}
  - {id: uav2, type: uav, config: ../agents/uav2.yaml}
  - {id: uav3, type: uav, config: ../agents/uav3.yaml}
  - {id: ugv1, type: ugv, config: ../agents/ugv1.yaml}
criteria: {alpha: 0.35, beta: 0.15, gamma: 0.5, delta: 0.7}
timing: {locate_s: 5.0, grab_s: 10.0, release_s: 10.0}
