# A cell for the real clip PrimitiveActions.mp4 (../shared/real-video/, README.md next to
# this file) that places nothing the hand moves: the mug is declared by its class and its
# colour, with no pose, and found from the hand that carries it and from the images
# (docs/perception.md, "Objects found by the hand" and "Objects found in the images").
# The bowl stays put: it keeps the pose measured in the first frame (README.md, "Cell").
#
# The classes are the shipped everyday ontology's (Mug and Bowl are Vessels, containers a
# mug is poured into): tableware.owl, which primitive_actions.cell.yaml loads, names a Mug
# and a Bowl of its own, so this cell does not load it.
#
# World frame: the centre of the mat's top face; x to the right and y up in the camera's
# image (y towards the operator), z up out of the mat, towards the camera. Units: metres,
# degrees. Colours: OpenCV's 8-bit HSV (hue 0..179), measured in the clip's first frame.
format: demo2prog/cell@1
name: real-primitive-actions-markerless
world_frame: world
ontologies: [everyday]

robots:
  ur5e:
    model: ur5e
    controller: ur
    # On the near side of the mat (the side away from the operator), facing it.
    base: {position: [0, -0.35, 0], rpy_deg: [0, 0, 90]}
    home_deg: [0, -90, 90, -90, -90, 0]
    end_effectors: [gripper]
    limits:
      max_tcp_speed: 1.0
      workspace: {min: [-0.42, -0.22, 0.0], max: [0.42, 0.22, 0.45]}   # over the mat
    speeds: {transfer: 0.5, approach: 0.08, joint: 1.5, blend: 0.02}

end_effectors:
  gripper:
    class: ParallelGripper
    model: Robotiq 2F-140          # opens to 0.14 m: the mug's body is 0.092 m across
    skills: [Grasp, Release, PickAndPlace, Pour]
    tcp: {position: [0, 0, 0.23]}
    mass: 1.0
    max_width: 0.14
    max_payload: 2.5
    force: 60
    signals:
      close: {output: 0}
      open: {output: 1}

object_classes:
  # Sizes as primitive_actions.cell.yaml has them (README.md): the mug's box takes in the handle.
  Mug:
    size: [0.13, 0.092, 0.10]
    mass: 0.35
    # From above, 2 cm below the rim, the fingers closing across the body (clear of the handle).
    grasp: {offset: {position: [0, 0, 0.03], rpy_deg: [180, 0, 90]}, approach: 0.08, width: 0.092, symmetry: 2}
    appearance: {hsv: [100, 45, 40, 120, 255, 255]}    # blue
  Bowl:
    size: [0.11, 0.11, 0.05]
    mass: 0.25
    appearance: {hsv: [52, 30, 80, 76, 160, 255]}      # green (a fixture: not looked for, its pose is given)

table: {id: mat, height: 0.0}

objects:
  mat: {class: Table, size: [0.80, 0.40, 0.004], pose: {position: [0, 0, -0.002]}}
  mug1: {class: Mug}                                   # no pose: the hand and the images find it
  bowl1: {class: Bowl, pose: {position: [0.21, -0.03, 0.025]}}

# The camera's pose and focal length from the mat's corners (README.md, "The camera").
cameras:
  camera: {calibration: primitive_actions.camera.yaml}
