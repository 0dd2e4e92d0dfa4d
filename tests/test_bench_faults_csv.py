"""The fault campaign's per-run CSV: rows survive the round trip, and a campaign split over
processes renders one table with the fault-free baselines and every failed run listed."""

import csv

from bench.faults import CSV_FIELDS, RunRow, read_rows, render, row_cells


def _write(path, rows):
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_FIELDS)
        for r in rows:
            w.writerow(row_cells(r))


def test_rows_round_trip(tmp_path):
    rows = [RunRow("paper_mission1", "none", 0, True, 11, 11, 11, 239.7, 0, [], [], [], "", 30.0),
            RunRow("paper_mission1", "grasp", 3, False, 9, 11, 11, 251.25, 2, [0.012, 0.5],
                   ["uav2"], ["B1.2"], "uav1/PU/B1.1: link lost, then more", 41.5)]
    _write(tmp_path / "a.csv", rows)
    assert read_rows(tmp_path / "a.csv") == rows


def test_split_campaign_renders_one_table(tmp_path):
    m1 = [RunRow("paper_mission1", "none", 0, True, 11, 11, 11, 200.0, 0, [], [], [], "", 1.0),
          RunRow("paper_mission1", "loss", 0, True, 11, 11, 11, 220.0, 0, [], [], [], "", 1.0),
          RunRow("paper_mission1", "loss", 1, True, 11, 11, 11, 240.0, 1, [0.03], [], [], "",
                 1.0)]
    m2 = [RunRow("paper_mission2", "none", 0, True, 20, 20, 20, 400.0, 0, [], [], [], "", 1.0),
          RunRow("paper_mission2", "uav_death", 0, False, 14, 16, 20, 380.0, 2,
                 [0.05, 0.2], [], [], "ugv1: link lost", 1.0)]
    _write(tmp_path / "m1.csv", m1)
    _write(tmp_path / "m2.csv", m2)
    text = render(read_rows(tmp_path / "m1.csv") + read_rows(tmp_path / "m2.csv"), "cmd")
    assert "paper_mission1 200.0 s, paper_mission2 400.0 s" in text
    loss = next(line for line in text.splitlines() if "| loss |" in line)
    assert "| 2 | 2/2 | 22/22 | +15 % | 0.5 | 30 / 30 ms |" in loss
    death = next(line for line in text.splitlines() if "| uav_death |" in line)
    assert "| 1 | 0/1 | 14/16 | -5 % | 2.0 | 125 / 200 ms |" in death
    assert "- paper_mission2 uav_death seed 0: ugv1: link lost" in text
