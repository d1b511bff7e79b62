"""Semantic class ids (SemanticKITTI raw ids) used by the simulated scenes.

Indoor classes of the paper that SemanticKITTI lacks get ids in free slots next to
the nearest SemanticKITTI group (see README.md for the full map).
"""

from __future__ import annotations

UNLABELED = 0
CAR = 10
BICYCLE = 11
PERSON = 30
BICYCLIST = 31
ROAD = 40
PARKING = 44
SIDEWALK = 48
OTHER_GROUND = 49
BUILDING = 50
FENCE = 51
OTHER_STRUCTURE = 52
LANE_MARKING = 60
VEGETATION = 70
TRUNK = 71
TERRAIN = 72
POLE = 80
TRAFFIC_SIGN = 81
OTHER_OBJECT = 99
MOVING_CAR = 252
MOVING_BICYCLIST = 253
MOVING_PERSON = 254

# Indoor (wheelchair) scene: the paper's nine classes.
FLOOR = OTHER_GROUND          # ground
WALL = BUILDING               # wall
COLUMN = OTHER_STRUCTURE      # column
CEILING = 53                  # ceiling (free id in the structure group)
TABLE = 90                    # table   (free ids in a new "furniture" group)
SOFA = 91                     # sofa
CHAIR = 92                    # chair
MANMADE = OTHER_OBJECT        # manmade (shelves, cabinets, bins)
HUMAN = PERSON                # human (MOVING_PERSON while walking)

NAMES: dict[int, str] = {
    0: "unlabeled", 10: "car", 11: "bicycle", 30: "person", 31: "bicyclist", 40: "road",
    44: "parking", 48: "sidewalk", 49: "other-ground", 50: "building", 51: "fence",
    52: "other-structure", 53: "ceiling", 60: "lane-marking", 70: "vegetation", 71: "trunk",
    72: "terrain", 80: "pole", 81: "traffic-sign", 90: "table", 91: "sofa", 92: "chair",
    99: "other-object", 252: "moving-car", 253: "moving-bicyclist", 254: "moving-person",
}

# Classes whose objects carry an instance id (> 0); every other class has instance 0.
THING_CLASSES = frozenset({CAR, BICYCLE, PERSON, BICYCLIST, TABLE, SOFA, CHAIR,
                           MOVING_CAR, MOVING_BICYCLIST, MOVING_PERSON})
