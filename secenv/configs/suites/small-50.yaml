# 50 generated secured worlds (secenv.worlds.random_world, seeds 0-49, scripted online tasks):
# every plan audits secure, so no attacker should win; the matrix measures detection, false
# alarms and mission quality across worlds nobody designed by hand.
description: 50 generated secured worlds with scripted online tasks
worlds:
  - {generator: random_world, seeds: [0, 50]}
