"""A keypoint tracker's stream through `toch refine`, end to end over real ZeroMQ sockets on
loopback: frames that carry only 21 keypoints (protocol revision 1.2), no MANO parameters, are
fitted, refined and answered with refined keypoints in the frame's own order.

The service runs as a subprocess with the shipped streaming model; the test is the tracker. The
hand's true keypoints are those of a hand of the service's own model: the service's answer to a
first, rough frame (its fit is a hand of the model, whatever the frame's points).
"""

import math
import os
import random
import subprocess
import sys
import tempfile
import time
import unittest

import helpers

sys.path.insert(0, os.path.join(helpers.REPO, "clients"))
from toch_client import TochClient, hand_message  # noqa: E402

TOCH = os.environ.get("TOCH_BIN", os.path.join(helpers.REPO, "build", "apps", "toch"))
WEIGHTS = os.path.join(helpers.REPO, "models", "streaming", "weights.pt")
NUM_FRAMES = 40
FRAME_NS = 33_333_333
HANDSHAKE_TRIES = 100
REPLY_TIMEOUT_MS = 10000
NOISE_SIGMA_M = 0.0015
DRIFT_M = 0.01  # over the stream, 7.5 mm/s: the smoothing lags about 1.5 mm (refiner.h)
SEED = 7
# MediaPipe landmark i is MANO keypoint MANO_OF_MEDIAPIPE[i] (docs/PROTOCOL.md).
MANO_OF_MEDIAPIPE = [0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20]


def rough_hand():
    """21 keypoints in MANO's order of a flat right hand, roughly: fingers along -x from the
    wrist, the thumb towards +z, in metres, 40 cm in front of the camera."""
    points = [[0.0, 0.0, 0.0]] * 21
    for finger, z in (("index", 0.025), ("middle", 0.005), ("pinky", -0.035), ("ring", -0.015)):
        base = {"index": 1, "middle": 4, "pinky": 7, "ring": 10}[finger]
        for k in range(3):
            points[base + k] = [-0.09 - 0.03 * k, 0.0, z]
        tip = {"index": 17, "middle": 18, "ring": 19, "pinky": 20}[finger]
        points[tip] = [-0.18, 0.0, z]
    for k in range(3):
        points[13 + k] = [-0.02 - 0.03 * k, 0.0, 0.03 + 0.02 * k]
    points[16] = [-0.11, 0.0, 0.09]
    return [[x, y + 0.02, z + 0.4] for x, y, z in points]


def mediapipe_order(mano):
    return [mano[MANO_OF_MEDIAPIPE[i]] for i in range(21)]


def keypoint_hand(points, order="mano", confidence=None):
    hand = {"side": "right", "keypoints": points, "keypoint_order": order}
    if confidence is not None:
        hand["confidence"] = confidence
    return hand


def distance(a, b):
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))


def mean_distance_mm(frames_a, frames_b):
    total = [distance(p, q) for a, b in zip(frames_a, frames_b) for p, q in zip(a, b)]
    return 1000 * sum(total) / len(total)


def second_difference_rms_mm(frames):
    """RMS over frames and keypoints of the second difference x[t+1] - 2 x[t] + x[t-1], mm: the
    jitter of a stream (a constant velocity has none)."""
    squares = []
    for t in range(1, len(frames) - 1):
        for k in range(21):
            d = [frames[t + 1][k][c] - 2 * frames[t][k][c] + frames[t - 1][k][c] for c in range(3)]
            squares.append(sum(x * x for x in d))
    return 1000 * math.sqrt(sum(squares) / len(squares))


class KeypointStreamTest(unittest.TestCase):
    def setUp(self):
        if not os.path.exists(WEIGHTS):
            self.fail("the shipped streaming model is missing: %s" % WEIGHTS)
        self.tmp = tempfile.TemporaryDirectory()
        self.addCleanup(self.tmp.cleanup)
        self.client = TochClient("tcp://127.0.0.1:*", "tcp://127.0.0.1:*", bind_frames=True,
                                 bind_refined=True)
        self.addCleanup(self.client.close)
        config = os.path.join(self.tmp.name, "live.yaml")
        with open(config, "w") as out:
            out.write("input: {endpoint: '%s', bind: false}\n" % self.client.frames_endpoint)
            out.write("output: {endpoint: '%s', bind: false}\n" % self.client.refined_endpoint)
            out.write("stats_interval_s: 0.2\nmodel: {streaming: '%s'}\n" % WEIGHTS)
            out.write("fitter: {time_budget_ms: 60000.0}\n")
            out.write("service: {queue: all}\n")  # every frame answered, however busy the host
        self.service = subprocess.Popen([TOCH, "refine", "--config", config, "--idle-exit-s", "5"],
                                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.addCleanup(self.stop_service)

    def stop_service(self):
        if self.service.poll() is None:
            self.service.terminate()
            self.service.wait(timeout=10)

    def next_refined(self, stream, min_seq):
        deadline = time.time() + REPLY_TIMEOUT_MS / 1000
        while time.time() < deadline:
            reply = self.client.receive(timeout_ms=100)
            if (reply and reply[0] == "refined" and reply[1]["stream"] == stream
                    and reply[1]["seq"] >= min_seq):
                return reply[1]
        self.fail("no refined message of %s within %d ms" % (stream, REPLY_TIMEOUT_MS))

    def model_hand(self):
        """The keypoints (MANO's order) and shape of a hand of the service's model: its fit of a
        rough frame, sent until the service has joined (ZeroMQ's slow joiner)."""
        for _ in range(HANDSHAKE_TRIES):
            self.client.send_frame("probe", 0, 0, keypoint_hand(rough_hand()))
            reply = self.client.receive(timeout_ms=100)
            if reply and reply[0] == "refined":
                refined = reply[1]
                self.assertEqual(refined["status"], "passthrough")  # no object
                self.assertEqual(refined["hand"]["keypoint_order"], "mano")
                self.assertEqual(len(refined["hand"]["pose"]), 48)
                self.assertNotIn("vertices", refined["hand"])
                return refined["hand"]["keypoints"], refined["hand"]["betas"]
        self.fail("the service never answered a keypoint frame")

    def test_a_free_hand_given_as_mediapipe_keypoints_keeps_its_motion_with_less_jitter(self):
        truth0, betas = self.model_hand()
        rng = random.Random(SEED)
        sent, answered, truth = [], [], []
        for t in range(NUM_FRAMES):
            # The hand drifts across the view, its keypoints with tracker noise.
            shift = DRIFT_M * t / NUM_FRAMES
            true_points = [[x + shift, y, z] for x, y, z in truth0]
            noisy = [[c + rng.gauss(0.0, NOISE_SIGMA_M) for c in p] for p in true_points]
            hand = keypoint_hand(mediapipe_order(noisy), "mediapipe")
            hand["betas"] = betas  # the tracker knows the hand's shape: held
            self.client.send_frame("cam0/right", t, (t + 1) * FRAME_NS, hand)
            refined = self.next_refined("cam0/right", t)
            self.assertEqual(refined["seq"], t)
            self.assertEqual(refined["status"], "passthrough")  # no object: smoothed
            self.assertEqual(refined["hand"]["keypoint_order"], "mediapipe")
            listed = refined["hand"]["keypoints"]
            self.assertEqual(len(listed), 21)
            self.assertEqual(refined["hand"]["betas"], betas)
            self.assertGreater(refined["lat_ns"]["fit"], 0)  # the keypoint fit ran
            # Back to MANO's order to compare.
            mano = [None] * 21
            for i, p in enumerate(listed):
                mano[MANO_OF_MEDIAPIPE[i]] = p
            sent.append(noisy)
            answered.append(mano)
            truth.append(true_points)

        # After the smoother's first frames: the answer follows the hand within a few mm...
        settled = slice(5, NUM_FRAMES)
        input_error = mean_distance_mm(sent[settled], truth[settled])
        output_to_input = mean_distance_mm(answered[settled], sent[settled])
        output_error = mean_distance_mm(answered[settled], truth[settled])
        self.assertLess(output_to_input, 5.0)
        self.assertLess(output_error, input_error)
        # ...and jitters less than the tracker.
        input_jitter = second_difference_rms_mm(sent)
        output_jitter = second_difference_rms_mm(answered)
        self.assertLess(output_jitter, 0.5 * input_jitter,
                        "jitter %.2f mm in, %.2f mm out" % (input_jitter, output_jitter))
        # The motion is kept: from the settled frames to the last, the answer moves as the hand.
        moved = [sum(answered[-1][k][c] - answered[5][k][c] for k in range(21)) / 21
                 for c in range(3)]
        truly_moved = [sum(truth[-1][k][c] - truth[5][k][c] for k in range(21)) / 21
                       for c in range(3)]
        self.assertLess(1000 * distance(moved, truly_moved), 2.0)
        sys.stderr.write("free hand: input error %.2f mm, output error %.2f mm, output to input "
                         "%.2f mm; jitter (RMS second difference) %.2f mm in, %.2f mm out\n"
                         % (input_error, output_error, output_to_input, input_jitter,
                            output_jitter))

    def test_keypoints_on_a_held_object_are_refined_and_answered_with_vertices_on_request(self):
        truth0, _ = self.model_hand()
        box = [[sx * 0.03, sy * 0.03, sz * 0.03] for sz in (-1, 1) for sy in (-1, 1)
               for sx in (-1, 1)]
        faces = [[0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5], [0, 1, 5], [0, 5, 4],
                 [2, 6, 7], [2, 7, 3], [0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6]]
        self.client.register_object("box", box, faces)
        # The box under the palm: 3 cm below the hand's middle knuckle.
        knuckle = truth0[4]
        centre = (knuckle[0], knuckle[1] - 0.04, knuckle[2])
        statuses = []
        confidence = [1.0] * 21
        confidence[20] = 0.0  # the pinky tip unseen
        for t in range(12):
            hand = keypoint_hand(truth0, "mano", confidence)
            hand["return_vertices"] = True
            self.client.send_frame("cam1/right", t, (t + 1) * FRAME_NS, hand, "box",
                                   (1, 0, 0, 0), centre)
            refined = self.next_refined("cam1/right", t)
            statuses.append(refined["status"])
            self.assertEqual(len(refined["hand"]["keypoints"]), 21)
            self.assertGreater(len(refined["hand"]["vertices"]), 21)
            self.assertEqual(len(refined["hand"]["vertices"][0]), 3)
        self.assertIn(statuses[-1], ("refined", "degraded"), statuses)
        self.assertEqual(statuses[0], "passthrough")


class HandMessageTest(unittest.TestCase):
    def test_points_go_out_without_parameters_unless_given(self):
        points = {"side": "left", "keypoints": [[0, 0, 0.5]] * 21, "keypoint_order": "mediapipe",
                  "confidence": [1] * 21}
        out = hand_message(points)
        for key in ("pose", "betas", "trans", "return_vertices"):
            self.assertNotIn(key, out)
        self.assertEqual(out["keypoint_order"], "mediapipe")
        self.assertEqual(out["keypoints"][3], [0.0, 0.0, 0.5])
        self.assertEqual(out["confidence"], [1.0] * 21)
        shaped = hand_message(dict(points, betas=[0.5] * 10, return_vertices=True))
        self.assertEqual(shaped["betas"], [0.5] * 10)
        self.assertTrue(shaped["return_vertices"])
        self.assertNotIn("pose", shaped)
        # Parameters still go out as before, with a pose by default.
        self.assertEqual(len(hand_message({"side": "right"})["pose"]), 48)


if __name__ == "__main__":
    unittest.main()
