"""The synthetic noise sets of `toch synth` against a real tracker's jitter: the four Leap Motion
recordings of tests/data/leap (Apache-2.0, see its README).

Both sides are measured by one estimator, the one `toch eval` reports as the input's keypoint
jitter: the median absolute second difference of every keypoint coordinate, over every frame,
divided by 0.6745·√6 (for i.i.d. noise of standard deviation σ on a motion smooth at the frame
rate, that is σ). Each stream is measured at its own rate (Leap about 115 Hz, the synthetic sets
30 Hz): i.i.d. noise per frame does not depend on the rate, and a Leap's motion adds less to a
second difference at its higher rate, so its figure is an upper bound of its jitter.
"""

import json
import os
import subprocess
import tempfile
import unittest

import numpy as np

import helpers
import leap_data
import loopback

MEDIAN_TO_SIGMA = 1.0 / (0.6744897501960817 * np.sqrt(6.0))


def keypoint_jitter_mm(keypoints):
    """The jitter estimate above of (N, 21, 3) keypoints in metres, in millimetres."""
    second = keypoints[2:] - 2.0 * keypoints[1:-1] + keypoints[:-2]
    return 1e3 * MEDIAN_TO_SIGMA * np.median(np.abs(second))


class NoiseSetsAgainstARealTrackerTest(unittest.TestCase):
    def test_every_synthetic_set_jitters_more_than_a_leap_motion(self):
        with tempfile.TemporaryDirectory() as tmp:
            data = os.path.join(tmp, "data")
            synth = subprocess.run([loopback.TOCH, "synth", "--config",
                                    os.path.join(helpers.REPO, "configs", "synth_tiny.yaml"),
                                    "--out", data], capture_output=True, text=True)
            self.assertEqual(synth.returncode, 0, synth.stdout + synth.stderr)
            report = os.path.join(tmp, "raw.json")
            run = subprocess.run([loopback.TOCH, "eval", "--data", data, "--methods", "raw",
                                  "--json", report], capture_output=True, text=True,
                                 cwd=helpers.REPO)
            self.assertEqual(run.returncode, 0, run.stdout + run.stderr)
            with open(report) as f:
                jitter = json.load(f)["input_jitter"]
        synthetic = {name: j["keypoints_mm"] for name, j in jitter.items()}
        self.assertEqual(set(synthetic), {"T0.01", "T0.02", "R-low", "R-high", "B", "tracker"})
        leap = {name: keypoint_jitter_mm(leap_data.load(name)[1]) for name in leap_data.NAMES}
        print("keypoint jitter, mm per frame and coordinate: Leap Motion %s; toch synth %s" % (
            ", ".join("%s %.3f" % kv for kv in sorted(leap.items())),
            ", ".join("%s %.3f" % kv for kv in sorted(synthetic.items()))))
        for name, value in leap.items():
            self.assertGreater(value, 0.0, name)  # a real recording is not frozen
            self.assertLess(value, min(synthetic.values()), name)


if __name__ == "__main__":
    unittest.main()
