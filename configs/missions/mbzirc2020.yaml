# mbzirc2020: a challenge-size wall (44 bricks in 4 layers, 7 orange) for 3 UAVs and the
# UGV in the 50 × 60 m arena of MBZIRC 2020 Challenge 2, piles spread over the arena.
format: 1
name: mbzirc2020
frame:
  origin: {lat: 24.4196, lon: 54.4370, alt: 5.0}
arena:
  x: [-25.0, 25.0]
  y: [-30.0, 30.0]
  ceiling: 20.0
piles:            # MBZIRC 2020 brick catalogue (defaults) is used as it is
  red:    {position: [-15.0, 15.0], heading_deg: 0, spares: 3}     # spares: bricks beyond
  green:  {position: [15.0, 18.0], heading_deg: 0, spares: 2}      # the wall's need, for
  blue:   {position: [-18.0, -15.0], heading_deg: 0, spares: 1}    # replacing lost ones
  orange: {position: [18.0, -20.0], heading_deg: 0, spares: 1}
wall:
  origin: [-5.0, 0.0]
  heading_deg: 0
  gap: 0.05
  layers:
    - [orange, red, red, green, blue, green, red, red, orange, green, green, blue, red, red]
    - [blue, green, red, orange, red, green, blue, orange, green, red, red]
    - [green, green, red, blue, red, red, orange, green, red, blue]
    - [red, red, green, blue, green, red, red, orange, red]
team:
  - {id: uav1, type: uav, config: ../agents/uav1.yaml}
  - {id: uav2, type: uav, config: ../agents/uav2.yaml}
  - {id: uav3, type: uav, config: ../agents/uav3.yaml}
  - {id: ugv1, type: ugv, config: ../agents/ugv1.yaml}
criteria: {alpha: 0.5, beta: 0.35, gamma: 0.15, delta: 0.7}
timing: {locate_s: 5.0, grab_s: 10.0, release_s: 10.0}
