# The workspace box for goals [m], world frame (= panda_link0), tray-surface centre.
# Goals for eval/collect are drawn uniformly in it, at least min_distance from the start;
# the controller node rejects goals outside it.
workspace:
  lower: [0.30, -0.40, 0.30]
  upper: [0.65, 0.40, 0.60]
  min_distance: 0.25        #: [m] from the start position (dynamic motions)
# The 'left' start (paper case study 2) draws goals on the right half: y below this.
left_start_goal_y_max: 0.0
