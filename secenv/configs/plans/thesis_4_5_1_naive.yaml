# A hand-written plan for the Sec. 4.5.1 scenario (simple plan form): each team's trajectory is
# given by keyframes [t, x, y] (linear in between); the co-observations default to the
# scenario's schedule (1-2 at t=8 and t=14, 2-3 at t=18) and robot 3 passes the camera at t=8.
# It meets every scheduled event and the speed limit, but it is NOT secure: several windows let
# a compromised robot reach Zone 2 or Zone 3 and still make its next meeting (see
# `secenv audit configs/plans/thesis_4_5_1_naive.yaml`). Some of them look safe under the
# thesis's ellipse with foci at the planned positions ("thesis" column), and are attackable
# only through the d_max slack of the verifications.
scenario: thesis_4_5_1
trajectories:
  - keyframes: [[0, 1.5, 0.5], [8, 2.3, 3.6], [14, 2.4, 6.0], [20, 1.5, 7.5]]
  - keyframes: [[0, 4.0, 0.5], [8, 2.4, 3.3], [14, 2.8, 5.8], [18, 4.55, 6.7], [20, 4.0, 7.5]]
  - keyframes: [[0, 6.5, 0.5], [8, 5.6, 4.2], [18, 4.9, 7.0], [20, 5.5, 7.5]]
