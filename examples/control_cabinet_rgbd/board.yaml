# The ChArUco calibration board of board.mcap (docs/calibration.md).
format: demo2prog/board@1
type: charuco
dictionary: DICT_5X5_50             # ArUco dictionary of the board's markers
squares: [7, 5]                     # along the board's x, along its y
square_length: 0.06                 # m, chessboard square edge
marker_length: 0.045                # m, marker edge inside a white square
world_frame: world
# The board frame: origin at the bottom-left outer corner of the board image, x along
# the bottom edge, y up the left edge, z out of the printed face. In the reference
# views the board lies face up on the table (3 mm thick) with its x axis along world y.
world_pose: {position: [0.62, -0.20, 0.003], rpy_deg: [0, 0, 90]}
reference: last                     # the views at the end in which the board lies still
