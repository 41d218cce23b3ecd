# Kitchen cell: a UR5e with a parallel gripper in front of a counter.
# The everyday actions come from kitchen.owl next to this file (no code).
format: demo2prog/cell@1
name: kitchen
world_frame: world
ontologies: [kitchen.owl]

robots:
  ur5e:
    model: ur5e
    controller: ur
    base: {position: [0, 0, 0], rpy_deg: [0, 0, 0]}
    home_deg: [0, -90, 90, -90, -90, 0]
    end_effectors: [gripper]
    limits:
      max_tcp_speed: 1.0
      workspace: {min: [-0.1, -0.6, 0.0], max: [0.85, 0.6, 0.7]}
    speeds: {transfer: 1.0, approach: 0.1, joint: 2.0, blend: 0.02}

end_effectors:
  gripper:
    class: ParallelGripper
    model: Robotiq 2F-140
    skills: [PickAndPlace, PutTeabag, CloseMilk, SqueezeSponge, ScratchSponge]
    tcp: {position: [0, 0, 0.23]}
    mass: 1.0
    max_width: 0.14
    force: 60
    signals:
      close: {output: 0}
      open: {output: 1}

object_classes:
  Teabag:
    size: [0.05, 0.04, 0.01]
    mass: 0.003
    grasp: {offset: {position: [0, 0, 0.0], rpy_deg: [180, 0, 90]}, approach: 0.06, width: 0.04}
  MilkLid:
    size: [0.04, 0.04, 0.02]
    mass: 0.004
    grasp: {offset: {position: [0, 0, 0.0], rpy_deg: [180, 0, 0]}, approach: 0.06, width: 0.04}
  Sponge:
    size: [0.09, 0.06, 0.03]
    mass: 0.01
    grasp: {offset: {position: [0, 0, 0.0], rpy_deg: [180, 0, 90]}, approach: 0.06, width: 0.06}
  Spoon:
    size: [0.14, 0.025, 0.01]
    mass: 0.02
    grasp: {offset: {position: [0, 0, 0.0], rpy_deg: [180, 0, 90]}, approach: 0.05, width: 0.025}
  Mug: {size: [0.08, 0.08, 0.10]}
  MilkBottle: {size: [0.08, 0.08, 0.22]}
  Basin: {size: [0.25, 0.20, 0.10]}
  Pan: {size: [0.22, 0.22, 0.05]}
  Tray: {size: [0.20, 0.15, 0.02]}
