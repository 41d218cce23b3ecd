# Control-cabinet assembly cell (after the kb-PbD paper, Fig. 7).
#
# A UR5e with a Robotiq 2F-85 gripper places terminal blocks and accessories; an ABB
# IRB 120 carrying a screwdriver spindle tightens the DIN-rail screws. The two robots
# take turns through a pair of digital I/O lines (docs/cell-format.md, "Interlock").
# World frame: the UR5e base, z up, the table top at z = 0. Units: metres, degrees.
format: demo2prog/cell@1
name: control-cabinet
world_frame: world

# Product ontologies: a name shipped with demo2prog, or an .owl file next to this one.
ontologies: [control_cabinet]

robots:
  ur5e:
    model: ur5e
    controller: ur
    base: {position: [0, 0, 0], rpy_deg: [0, 0, 0]}
    home_deg: [0, -90, 90, -90, -90, 0]
    end_effectors: [gripper]
    limits:
      max_tcp_speed: 1.0            # m/s
      workspace: {min: [-0.1, -0.6, 0.0], max: [0.85, 0.6, 0.6]}
    speeds: {transfer: 1.0, approach: 0.12, joint: 2.0, blend: 0.02}
    signals:
      turn_out: {output: 4}         # wired to irb120's turn_in
      turn_in: {input: 4}           # wired to irb120's turn_out
  irb120:
    model: irb120
    controller: abb
    base: {position: [1.0, 0, 0], rpy_deg: [0, 0, 180]}
    home_deg: [0, 0, 0, 0, 30, 0]
    end_effectors: [spindle]
    limits:
      max_tcp_speed: 1.5
      workspace: {min: [0.35, -0.4, 0.0], max: [1.2, 0.4, 0.5]}
    speeds: {transfer: 1.0, approach: 0.05, joint: 3.0, blend: 0.01}
    signals:
      turn_out: {output: 1, abb_name: do_turn_out}
      turn_in: {input: 1, abb_name: di_turn_in}

end_effectors:
  gripper:
    class: ParallelGripper
    model: Robotiq 2F-85
    actuation_time: 0.3             # s the fingers take to open or close on a part
    skills: [Grasp, Release, PickAndPlace, InsertTerminalBlock]
    tcp: {position: [0, 0, 0.174]}
    mass: 0.925
    max_width: 0.085
    max_payload: 5.0
    force: 40
    signals:
      close: {output: 0}
      open: {output: 1}
  spindle:
    class: ScrewdriverSpindle
    model: electric screwdriver spindle
    skills: [ScrewTighten]
    tcp: {position: [0, 0, 0.20]}
    mass: 1.1
    run_time: 1.5                   # s per screw
    signals:
      run: {output: 2, abb_name: do_spindle_run}

# What the robots need to know per object class: bounding box (centred on the object
# frame), mass, how the gripper takes it (TCP pose in the object frame, stand-off) and,
# for hand tools, the working point.
object_classes:
  TerminalBlock:
    size: [0.045, 0.0062, 0.040]
    mass: 0.012
    grasp: {offset: {position: [0, 0, 0.008], rpy_deg: [180, 0, 0]}, approach: 0.06, width: 0.045}
  GroundTerminalBlock:
    size: [0.045, 0.0082, 0.040]
    grasp: {offset: {position: [0, 0, 0.008], rpy_deg: [180, 0, 0]}, approach: 0.06, width: 0.045}
  EndBracket:
    size: [0.045, 0.009, 0.035]
    mass: 0.008
    grasp: {offset: {position: [0, 0, 0.008], rpy_deg: [180, 0, 0]}, approach: 0.06, width: 0.045}
  MarkerStrip:
    size: [0.006, 0.05, 0.004]
    mass: 0.002
    grasp: {offset: {position: [0, 0, 0.0], rpy_deg: [180, 0, 0]}, approach: 0.05, width: 0.006}
  DuctCover:
    size: [0.045, 0.18, 0.006]
    mass: 0.03
    grasp: {offset: {position: [0, 0, 0.0], rpy_deg: [180, 0, 0]}, approach: 0.06, width: 0.045}
  Screwdriver:
    size: [0.026, 0.026, 0.20]
    tip: {position: [0, 0, -0.10]}
  Screw:
    size: [0.008, 0.008, 0.004]
    tool_offset: {position: [0, 0, 0.002], rpy_deg: [180, 0, 0]}   # spindle TCP on the screw head
  DinRail: {size: [0.035, 0.40, 0.0075]}
  MountingPlate: {size: [0.30, 0.50, 0.01]}
  WireDuct: {size: [0.04, 0.40, 0.04]}
  Tray: {}
  ToolHolder: {size: [0.05, 0.05, 0.09]}

# Objects the recording does not describe fully (here: tray sizes).
objects:
  tray_blocks: {class: Tray, size: [0.14, 0.16, 0.02]}
  tray_parts: {class: Tray, size: [0.16, 0.22, 0.02]}
  # The screwdriver stands in its holder out of the UR5e's way in production: where the
  # operator had it (0.18, 0.14), the upper arm reaching the duct passes through it.
  holder1: {class: ToolHolder, pose: {position: [0.0, 0.45, 0.045]}}
  sd1: {class: Screwdriver, pose: {position: [0.0, 0.45, 0.16]}}
