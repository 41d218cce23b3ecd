# Machine-panel cell (after seed 001): a UR5e with a parallel gripper in front of a
# control panel with toggle switches, push buttons, a crank and a stage on a rail.
# The gripper flips, pushes and turns with its closed fingers and slides the stage.
format: demo2prog/cell@1
name: switch-panel
world_frame: world
ontologies: [switch_panel]

robots:
  ur5e:
    model: ur5e
    controller: ur
    base: {position: [0, 0, 0], rpy_deg: [0, 0, 0]}
    home_deg: [0, -90, 90, -90, -90, 0]
    end_effectors: [gripper]
    limits:
      max_tcp_speed: 1.0
      workspace: {min: [-0.1, -0.6, 0.05], max: [0.85, 0.6, 0.7]}
    speeds: {transfer: 1.0, approach: 0.1, joint: 2.0, blend: 0.02}

end_effectors:
  gripper:
    class: ParallelGripper
    model: Robotiq 2F-85
    actuation_time: 0.3             # s the fingers take to open or close on a part
    skills: [PickAndPlace, FlipSwitch, PushButton, TurnHandle, MoveWhileGrasping]
    tcp: {position: [0, 0, 0.174]}
    mass: 0.925
    max_width: 0.085
    force: 40
    signals:
      close: {output: 0}
      open: {output: 1}

object_classes:
  ToggleSwitch:
    size: [0.012, 0.012, 0.03]
    tool_offset: {position: [0, 0, 0.012], rpy_deg: [180, 0, 0]}   # fingertips at the lever tip
    stroke: 0.014                                                   # travel through the lever
  Button:
    size: [0.03, 0.03, 0.01]
    tool_offset: {position: [0, 0, 0.005], rpy_deg: [180, 0, 0]}
    stroke: 0.004
  Crank:
    size: [0.12, 0.12, 0.02]
    grasp: {offset: {position: [0.05, 0, 0.045], rpy_deg: [180, 0, 0]}, approach: 0.05, width: 0.02}
  LinearStage:
    size: [0.06, 0.06, 0.03]
    mass: 0.2
    grasp: {offset: {position: [0, 0, 0.012], rpy_deg: [180, 0, 90]}, approach: 0.05, width: 0.06}
  Rail: {size: [0.03, 0.40, 0.02]}
  ControlPanel: {size: [0.40, 0.50, 0.10]}
