# Dual-arm toy-box cell (after seed 004's bi-manual lid task).
#
# Two ABB IRB 120 arms on one controller (MultiMove) stand on either side of the table,
# facing each other. The operator's left hand is done by the left arm, the right hand by
# the right arm; what both hands did together (the lid onto the box) the two arms do as
# one synchronised motion, the right arm following the left arm's flange.
# World frame: the operator's table, x away from the operator, z up, table top at z = 0.
format: demo2prog/cell@1
name: lid-box
world_frame: world
ontologies: [lid_box]

robots:
  rob_l:
    model: irb120
    controller: abb
    base: {position: [0.45, 0.55, 0], rpy_deg: [0, 0, -90]}
    home_deg: [0, -10, 20, 0, 60, 0]
    end_effectors: [gripper_l]
    limits:
      max_tcp_speed: 1.5
      workspace: {min: [0.1, -0.2, 0.0], max: [0.8, 0.6, 0.5]}
    speeds: {transfer: 1.0, approach: 0.1, joint: 3.0, blend: 0.01}
  rob_r:
    model: irb120
    controller: abb
    base: {position: [0.45, -0.55, 0], rpy_deg: [0, 0, 90]}
    home_deg: [0, -10, 20, 0, 60, 0]
    end_effectors: [gripper_r]
    limits:
      max_tcp_speed: 1.5
      workspace: {min: [0.1, -0.6, 0.0], max: [0.8, 0.2, 0.5]}
    speeds: {transfer: 1.0, approach: 0.1, joint: 3.0, blend: 0.01}

# The operator's hands and the arms that do their work; the arms share a controller, so
# they synchronise in software (WaitSyncTask, SyncMoveOn/Off) rather than through I/O.
dual_arm:
  left: rob_l
  right: rob_r
  master: rob_l                     # leads motions both arms make together

end_effectors:
  gripper_l: &gripper
    class: ParallelGripper
    model: Robotiq 2F-85
    actuation_time: 0.3
    skills: [Grasp, Release, PickAndPlace, PutInBox, PlaceLid]
    tcp: {position: [0, 0, 0.174]}
    mass: 0.925
    max_width: 0.085
    max_payload: 5.0
    force: 40
    signals:
      close: {output: 0, abb_name: do_grip_l_close}
      open: {output: 1, abb_name: do_grip_l_open}
  gripper_r:
    <<: *gripper
    signals:                        # one controller: each gripper has its own outputs
      close: {output: 2, abb_name: do_grip_r_close}
      open: {output: 3, abb_name: do_grip_r_open}

object_classes:
  ToyBlock:
    size: [0.04, 0.04, 0.04]
    mass: 0.02
    grasp: {offset: {position: [0, 0, 0.008], rpy_deg: [180, 0, 90]}, approach: 0.06, width: 0.04}
  ToyCup:
    size: [0.05, 0.05, 0.06]
    mass: 0.02
    grasp: {offset: {position: [0, 0, 0.015], rpy_deg: [180, 0, 90]}, approach: 0.06, width: 0.05}
  BoxLid:
    size: [0.17, 0.27, 0.025]
    mass: 0.15
    # The lid has a grip hole near each short edge (seed 004: "the grippers in the holes
    # of the lid"): each arm comes down into the hole on its side and closes on its
    # 20 mm width.
    two_arm_grasp:
      left: {offset: {position: [0, 0.115, 0.0], rpy_deg: [180, 0, 90]}}
      right: {offset: {position: [0, -0.115, 0.0], rpy_deg: [180, 0, 90]}}
      approach: 0.05
      width: 0.02
  Box: {size: [0.16, 0.26, 0.07]}
