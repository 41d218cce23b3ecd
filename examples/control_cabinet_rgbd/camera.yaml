# Camera calibration written by `demo2prog calibrate` (docs/calibration.md).
# From board.mcap with the board board.yaml: 22 views of 22 frames,
# camera pose from 4 reference views (9.000-10.500 s, RMS 0.086 px).
format: demo2prog/camera@1
frame_id: camera_color_optical_frame
world_frame: world
image_size: [640, 480]          # width, height (px)
camera_matrix:                      # K (px): fx 0 cx / 0 fy cy / 0 0 1, pixel centres at integers
  - [693.028291, 0.0, 324.169158]
  - [0.0, 692.131688, 237.834284]
  - [0.0, 0.0, 1.000000]
distortion_model: plumb_bob
distortion: [-0.005274628, 0.029595553, 0.000160237, 0.000393435, 0.0]   # k1, k2, p1, p2, k3
pose:                               # the optical frame (x right, y down, z forward) in the world frame
  position: [0.430088, -0.019435, 1.019521]
  orientation: [-0.688002305, 0.725384864, 0.001799319, 0.021596087]
rms_px: 0.0926                       # RMS reprojection error of the intrinsics
