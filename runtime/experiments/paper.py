"""The paper's published numbers: Table III (with its A* column) and the summary statements of its
Evaluation section, by our arena names (its environments 1..8 = open1..3, obstacle1..3,
complex1..2). Times are ARGoS steps (ticks of 0.1 s), lengths metres, reductions per cent.
"""

from __future__ import annotations

# Table III's A* path length (m) per environment.
PAPER_ASTAR_M: dict[str, float] = {
    "open1": 5.00,
    "open2": 5.64,
    "open3": 6.645,
    "obstacle1": 7.215,
    "obstacle2": 7.945,
    "obstacle3": 8.625,
    "complex1": 7.155,
    "complex2": 9.56,
}

# The paper's Table III, by our arena names (its environments 1..8). Times are ARGoS steps
# (ticks of 0.1 s), lengths metres, resource reduction per cent.
PAPER_TABLE_III: dict[str, dict[str, float]] = {
    "open1": {"env": 1, "time_subgoal": 4677, "time_ta": 5047,
              "path_subgoal_m": 6.57, "path_ta_m": 5.015, "resource_reduction_pct": 77.1},
    "open2": {"env": 2, "time_subgoal": 7348, "time_ta": 2389,
              "path_subgoal_m": 7.375, "path_ta_m": 5.22, "resource_reduction_pct": 75.4},
    "open3": {"env": 3, "time_subgoal": 5977, "time_ta": 5026,
              "path_subgoal_m": 7.475, "path_ta_m": 5.93, "resource_reduction_pct": 75.4},
    "obstacle1": {"env": 4, "time_subgoal": 9754, "time_ta": 8383,
                  "path_subgoal_m": 9.88, "path_ta_m": 7.91, "resource_reduction_pct": 52.5},
    "obstacle2": {"env": 5, "time_subgoal": 10124, "time_ta": 8164,
                  "path_subgoal_m": 7.515, "path_ta_m": 7.31, "resource_reduction_pct": 49.2},
    "obstacle3": {"env": 6, "time_subgoal": 14471, "time_ta": 15280,
                  "path_subgoal_m": 10.05, "path_ta_m": 9.155, "resource_reduction_pct": 47.1},
    "complex1": {"env": 7, "time_subgoal": 10464, "time_ta": 7679,
                 "path_subgoal_m": 7.115, "path_ta_m": 7.295, "resource_reduction_pct": 76.2},
    "complex2": {"env": 8, "time_subgoal": 20123, "time_ta": 19770,
                 "path_subgoal_m": 10.57, "path_ta_m": 10.46, "resource_reduction_pct": 42.9},
}


for _name, _row in PAPER_TABLE_III.items():
    _row["astar_m"] = PAPER_ASTAR_M[_name]


# The paper's summary statements (Evaluation section), per cent.
PAPER_SUMMARY: dict[str, float] = {
    "test_cases": 40,
    "baseline_success_pct": 80.0,
    "baseline_shorter_than_astar_pct": 25.0,
    "ta_shorter_than_astar_pct": 40.0,
    "ta_shorter_than_baseline_pct": 100.0,
    "ta_faster_pct": 87.5,
    "mean_resource_reduction_pct": 61.93,
}
