# Joint acceleration and jerk limits of the shipped robot models, deg/s² and deg/s³.
# The makers publish joint speeds (in the URDFs) but not these: they are estimates of
# what the controllers allow at full speed, used for time-optimal timing and cycle-time
# estimates (jerk: full acceleration reached in 0.05 s). A cell overrides them with
# limits: joint_acceleration_deg / joint_jerk_deg.
ur5e:
  acceleration_deg: [480, 480, 480, 480, 480, 480]
  jerk_deg: [9600, 9600, 9600, 9600, 9600, 9600]
irb120:
  acceleration_deg: [1200, 1200, 1200, 2400, 2400, 2400]
  jerk_deg: [24000, 24000, 24000, 48000, 48000, 48000]
