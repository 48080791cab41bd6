"""The Leap Motion recordings of tests/data/leap (Apache-2.0, see its README) as MANO-ordered
keypoint arrays, for any test that wants real hand motion.

    import leap_data
    t_ns, keypoints = leap_data.load("grab")      # (N,) int64 ns, (N, 21, 3) metres
    for name in leap_data.NAMES: ...

The keypoints are those `clients/adapters/leap.py` publishes: MANO's 21 (order "mano"), metres,
in Leap's device frame (x right, y up, z towards the user).
"""

import os
import sys

import helpers

sys.path.insert(0, os.path.join(helpers.REPO, "clients", "adapters"))
import leap  # noqa: E402

DIR = os.path.join(helpers.REPO, "tests", "data", "leap")
NAMES = ("grab", "pinch", "HandSplay-110fps", "wave")


def path(name):
    """The file of the recording `name` (one of NAMES)."""
    return os.path.join(DIR, name + ".json.lz")


def load(name):
    """(t_ns (N,), keypoints (N, 21, 3)) of the right hand of the recording `name`."""
    return leap.load_recording(path(name))
