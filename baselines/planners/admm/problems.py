"""Small planning problems shared by the tests and ``benchmarks/planner.py``."""

#: two teams crossing a 5 x 4 m field side by side, co-observing at t = 4, 8 and 12, with a
#: forbidden square 0.6 m beside team 2's straight line: secured, it needs every constraint
#: family but obstacles and waypoints, and plans in seconds
SMALL_SECURED = {
    "name": "small",
    "bounds": [[0, 0], [5, 4]],
    "horizon": 16,
    "v_max": 0.5,
    "d_max": 0.4,
    "forbidden": [{"name": "F", "vertices": [[2.2, 3.1], [2.8, 3.1], [2.8, 3.7], [2.2, 3.7]]}],
    "teams": [{"start": [0.5, 1.5], "goal": [4.5, 1.5]}, {"start": [0.5, 2.5], "goal": [4.5, 2.5]}],
    "schedule": [{"teams": [1, 2], "t": 4}, {"teams": [1, 2], "t": 8}, {"teams": [1, 2], "t": 12}],
}
