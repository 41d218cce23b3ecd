# Grasp types of the kinematic hand model (demo2prog/handmodel.py), in degrees.
#
# fingers: index, middle, ring, pinky as [MCP flexion, PIP, DIP, abduction]
#          (abduction positive towards the thumb)
# thumb:   [abduction in the palm plane, opposition out of it, MCP flexion, IP flexion]
# contacts: landmarks around the held part; their centroid is the grasp point.
# prehensile: false for hand shapes that hold nothing (the open hand, pointing); the
#          hand-action state machine only starts a grasp on a prehensile shape.
#
# The set of grasp classes is this file: add an entry (and an individual of the same
# name in ontology/grasp.owl), then retrain with `demo2prog train grasp`.
NoGrasp:
  fingers: [[5, 5, 3, 8], [5, 5, 3, 0], [5, 5, 3, -8], [5, 5, 3, -15]]
  thumb: [50, 10, 5, 5]
  contacts: [4, 8]
  prehensile: false
Point:
  fingers: [[5, 5, 3, 0], [75, 95, 60, 0], [80, 95, 60, -3], [80, 90, 55, -6]]
  thumb: [12, 40, 35, 30]
  contacts: [8]
  prehensile: false
SmallDiameter:
  fingers: [[55, 85, 45, 2], [60, 90, 50, 0], [65, 90, 50, -3], [70, 85, 45, -6]]
  thumb: [0, 39, 8, -6]
  contacts: [4, 7, 11]
Tripod:
  fingers: [[50, 60, 25, 5], [55, 65, 25, -2], [70, 85, 45, -5], [75, 85, 45, -8]]
  thumb: [18, 48, 24, -2]
  contacts: [4, 8, 12]
TipPinch:
  fingers: [[50, 70, 40, 5], [55, 75, 40, 0], [60, 80, 40, -5], [65, 80, 40, -10]]
  thumb: [33, 30, 44, 6]
  contacts: [4, 8]
IndexFingerExtension:
  fingers: [[8, 8, 4, 0], [65, 95, 55, 0], [70, 95, 55, -3], [75, 90, 50, -6]]
  thumb: [6, 36, 24, -6]
  contacts: [4, 11, 15]
AdductedThumb:
  fingers: [[60, 80, 40, 0], [62, 82, 42, 0], [65, 85, 45, -3], [70, 85, 45, -6]]
  thumb: [4, 4, 8, 6]
  contacts: [3, 6, 10]
