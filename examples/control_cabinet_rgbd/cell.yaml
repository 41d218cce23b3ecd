# Control-cabinet cell with a camera: parts carry ArUco markers and are localised in
# the recording's RGB-D images (docs/perception.md, "Objects from markers").
#
# A UR5e with a Robotiq 2F-85 gripper. The overhead camera's intrinsics and pose in
# the world come from camera.yaml, written by
#   demo2prog calibrate board.mcap --board board.yaml -o camera.yaml
# World frame: the UR5e base, z up, the table top at z = 0. Units: metres, degrees.
format: demo2prog/cell@1
name: control-cabinet-rgbd
world_frame: world
ontologies: [control_cabinet]

markers:
  dictionary: DICT_4X4_50           # every marker of this cell
cameras:
  camera_color_optical_frame: {calibration: camera.yaml}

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

# Per class: bounding box, grasp and, for marked parts, where the marker label sits
# (its centre in the object frame, z out of the face; the label is 0.2 mm thick).
object_classes:
  TerminalBlock:
    size: [0.045, 0.0062, 0.040]
    mass: 0.012
    grasp: {offset: {position: [0, 0, 0.008], rpy_deg: [180, 0, 90]}, approach: 0.06, width: 0.0062}
  DuctCover:
    size: [0.045, 0.18, 0.006]
    mass: 0.03
    grasp: {offset: {position: [0, 0, 0.0], rpy_deg: [180, 0, 0]}, approach: 0.06, width: 0.045}
    marker: {size: 0.033, pose: {position: [0, 0.05, 0.0032], rpy_deg: [0, 0, 90]}}
  ToolHolder:
    size: [0.05, 0.05, 0.09]
    mass: 0.2
    grasp: {offset: {position: [0, 0, 0.03], rpy_deg: [180, 0, 0]}, approach: 0.06, width: 0.05}
    marker: {size: 0.036, pose: {position: [0, 0, 0.0452]}}
  DinRail: {size: [0.035, 0.40, 0.0075]}
  MountingPlate: {size: [0.30, 0.50, 0.01]}
  WireDuct: {size: [0.04, 0.40, 0.04]}
  Tray: {}

# The marked objects (a marker's id belongs to its object) and the tray sizes.
objects:
  plate1: {class: MountingPlate, marker: {id: 1, size: 0.05, pose: {position: [-0.115, 0.205, 0.0052]}}}
  tray_parts: {class: Tray, size: [0.16, 0.22, 0.02], marker: {id: 2, size: 0.04, pose: {position: [-0.04, -0.06, 0.0102]}}}
  tray_blocks: {class: Tray, size: [0.14, 0.16, 0.02]}
  cv1: {class: DuctCover, marker: {id: 3}}
  holder1: {class: ToolHolder, marker: {id: 4}}
