"""The tracker adapters (clients/adapters/) run as a user runs them, over real ZeroMQ sockets on
loopback: what they publish, decoded off the wire and checked against docs/PROTOCOL.md, and the
real `toch refine` answering every frame (in the frame's keypoint order for the keypoint
adapters), `toch eval` and `toch replay` on an imported capture."""

import json
import os
import subprocess
import sys
import tempfile
import time
import unittest

import msgpack
import numpy as np
import zmq

import adapter_helpers
import helpers
import leap_data
import loopback
from adapter_helpers import PYTHON, ADAPTERS, RefineService, run_adapter

sys.path.insert(0, helpers.SCRIPTS)
import tochhand  # noqa: E402

WIRE_TIMEOUT_S = 60
DEFAULT_HAND = os.path.join(helpers.REPO, "data", "hand", "webxr_right.tochhand")
# MediaPipe's landmark k is MANO's keypoint MEDIAPIPE_FROM_MANO[k] (docs/PROTOCOL.md).
MEDIAPIPE_FROM_MANO = [0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20]


class WireTest(unittest.TestCase):
    """What an adapter sends, received by a SUB that stands in for toch refine's input."""

    def setUp(self):
        tmp = tempfile.TemporaryDirectory()
        self.addCleanup(tmp.cleanup)
        self.tmp = tmp.name

    def capture(self, name, *args):
        """(the adapter's CompletedProcess-like result, [(topic, payload)]) of one run."""
        sub = zmq.Context.instance().socket(zmq.SUB)
        sub.setsockopt(zmq.LINGER, 0)
        sub.setsockopt(zmq.SUBSCRIBE, b"frame")
        sub.setsockopt(zmq.SUBSCRIBE, b"object")
        sub.bind("tcp://127.0.0.1:*")
        endpoint = sub.getsockopt_string(zmq.LAST_ENDPOINT)
        process = subprocess.Popen([PYTHON, os.path.join(ADAPTERS, name + ".py")]
                                   + [str(a) for a in args] + ["--endpoint", endpoint],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        messages = []
        deadline = time.monotonic() + WIRE_TIMEOUT_S
        while time.monotonic() < deadline:
            if sub.poll(200):
                topic, payload = sub.recv_multipart()
                messages.append((topic.decode(), msgpack.unpackb(payload, raw=False)))
            elif process.poll() is not None:
                break
        out, err = process.communicate(timeout=WIRE_TIMEOUT_S)
        sub.close()
        self.assertEqual(process.returncode, 0, err)
        return out, messages

    def assertKeypointFrames(self, frames, order, stream):
        """Every frame is a protocol v1 frame whose hand is 21 keypoints, with +1 seqs."""
        self.assertTrue(frames)
        for seq, (topic, f) in enumerate(frames):
            self.assertEqual(topic, "frame")
            self.assertEqual((f["v"], f["stream"], f["seq"]), (1, stream, seq))
            self.assertIsInstance(f["t_ns"], int)
            hand = f["hand"]
            self.assertEqual(np.shape(hand["keypoints"]), (21, 3))
            self.assertTrue(all(isinstance(x, float) for p in hand["keypoints"] for x in p))
            self.assertEqual(hand["keypoint_order"], order)
            self.assertIn(hand["side"], ("right", "left"))
            self.assertFalse({"pose", "rotmats", "pca"} & set(hand), hand.keys())
            if "confidence" in hand:
                self.assertEqual(len(hand["confidence"]), 21)
                self.assertTrue(all(0.0 <= c <= 1.0 for c in hand["confidence"]))
        times = [f["t_ns"] for _, f in frames]
        self.assertEqual(times, sorted(times))

    def test_leap_recording_as_mano_keypoints(self):
        out, messages = self.capture("leap", leap_data.path("wave"), "--rate", 500)
        self.assertKeypointFrames(messages, "mano", "leap/right")
        self.assertEqual(len(messages), 111)
        t_ns, keypoints = leap_data.load("wave")
        self.assertEqual([f["t_ns"] for _, f in messages], list(t_ns))
        np.testing.assert_allclose(messages[50][1]["hand"]["keypoints"], keypoints[50])
        self.assertRegex(out, r"sent 111 frames \(leap/right: 111\) to .*; send time after due")

    def test_mediapipe_results_as_mediapipe_keypoints(self):
        world = np.random.default_rng(1).normal(0.0, 0.04, (21, 3))
        frames = [{"t_ns": 1000 + i * 33_000_000,
                   "hands": [{"handedness": "Right", "score": 0.95,
                              "world_landmarks": (world * (1 + 0.01 * i)).tolist()}]}
                  for i in range(5)]
        path = os.path.join(self.tmp, "mp.json")
        with open(path, "w") as out:
            json.dump({"frames": frames}, out)
        _, messages = self.capture("mediapipe", path, "--wrist-position", 0, 0, 0.5,
                                   "--stream", "cam0")
        self.assertKeypointFrames(messages, "mediapipe", "cam0/right")
        self.assertEqual([f["t_ns"] for _, f in messages], [f["t_ns"] for f in frames])
        np.testing.assert_allclose(messages[0][1]["hand"]["keypoints"][0], [0, 0, 0.5])
        self.assertEqual(messages[0][1]["hand"]["confidence"], [0.95] * 21)

    def test_keypoints_csv_with_an_object_and_its_mesh(self):
        rows = ["t," + ",".join("%s%d" % (a, k) for k in range(21) for a in "xyz")]
        for i in range(4):
            rows.append(",".join(["%g" % (0.1 * i)] + ["%g" % (k + i) for k in range(63)]))
        path = os.path.join(self.tmp, "k.csv")
        with open(path, "w") as out:
            out.write("\n".join(rows) + "\n")
        mesh = adapter_helpers.write_box_ply(os.path.join(self.tmp, "box.ply"))
        poses = adapter_helpers.object_poses_json(os.path.join(self.tmp, "p.json"), 4)
        _, messages = self.capture("keypoints_csv", path, "--units", "mm", "--object", "box",
                                   "--object-poses", poses, "--object-mesh", mesh)
        self.assertEqual(messages[0][0], "object")  # the mesh comes before the first frame
        self.assertEqual(messages[0][1]["id"], "box")
        self.assertEqual(len(messages[0][1]["verts"]), 24)
        self.assertEqual(len(messages[0][1]["faces"]), 36)
        frames = messages[1:]
        self.assertKeypointFrames(frames, "mano", "keypoints/right")
        self.assertEqual([f["t_ns"] for _, f in frames], [0, 100000000, 200000000, 300000000])
        np.testing.assert_allclose(frames[2][1]["hand"]["keypoints"][1], [0.005, 0.006, 0.007])
        self.assertEqual(frames[3][1]["obj"], {"id": "box", "T": np.eye(4).ravel().tolist()})

    def test_nothing_is_sent_before_a_late_subscriber_joins(self):
        path = os.path.join(self.tmp, "hamer.npz")
        np.savez(path, **adapter_helpers.hamer_sample(5))
        endpoint = "tcp://127.0.0.1:%d" % loopback.free_port()
        process = subprocess.Popen([PYTHON, os.path.join(ADAPTERS, "hamer.py"), path, "--rate",
                                    "100", "--bind", "--endpoint", endpoint],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(1.0)  # the adapter has bound and waits; a PUB would have sent into the void
        sub = zmq.Context.instance().socket(zmq.SUB)
        sub.setsockopt(zmq.LINGER, 0)
        sub.setsockopt(zmq.SUBSCRIBE, b"frame")
        sub.connect(endpoint)
        seqs = []
        while len(seqs) < 5 and sub.poll(WIRE_TIMEOUT_S * 1000):
            seqs.append(msgpack.unpackb(sub.recv_multipart()[1])["seq"])
        sub.close()
        _, err = process.communicate(timeout=WIRE_TIMEOUT_S)
        self.assertEqual(process.returncode, 0, err)
        self.assertEqual(seqs, [0, 1, 2, 3, 4])

    def test_no_subscriber_is_a_clear_error(self):
        path = os.path.join(self.tmp, "hamer.npz")
        np.savez(path, **adapter_helpers.hamer_sample(2))
        result = run_adapter("hamer", path, "--rate", 30, "--endpoint",
                             "tcp://127.0.0.1:%d" % loopback.free_port(), "--wait-s", 0.5)
        self.assertEqual(result.returncode, 2)
        self.assertIn("no subscriber joined", result.stderr)
        self.assertNotIn("Traceback", result.stderr)


class RefineTest(unittest.TestCase):
    """Adapters feeding the real `toch refine`: every frame is answered."""

    def setUp(self):
        if not os.path.exists(loopback.WEIGHTS):
            self.fail("the shipped streaming model is missing: %s" % loopback.WEIGHTS)
        tmp = tempfile.TemporaryDirectory()
        self.addCleanup(tmp.cleanup)
        self.tmp = tmp.name
        self.box = adapter_helpers.write_box_ply(os.path.join(self.tmp, "box.ply"))

    def assertAnswered(self, replies, stream, count):
        self.assertEqual([r["seq"] for r in replies], list(range(count)))
        self.assertTrue(all(r["stream"] == stream for r in replies))
        statuses = [(r["status"], r.get("reason")) for r in replies]
        # An in-band mesh is registered off the receive path (docs/PROTOCOL.md), so on a busy
        # host the first frames may come before it is ready and pass through as unknown; then
        # the warm-up.
        first = 0
        while first < len(statuses) and statuses[first] == ("passthrough", "unknown_object"):
            first += 1
        self.assertLess(first, count - 2, statuses)
        self.assertEqual(statuses[first:first + 2], [("passthrough", "warmup")] * 2, statuses)
        rest = [status for status, _ in statuses[first + 2:]]
        self.assertIn("refined", rest, statuses)
        self.assertTrue(set(rest) <= {"refined", "degraded"}, statuses)

    def test_hamer_rotmats_with_foundationpose_object_poses(self):
        n = 8
        sample = adapter_helpers.hamer_sample(n)
        sample["t_ns"] = np.arange(n) * 33_333_333
        path = os.path.join(self.tmp, "hamer.npz")
        np.savez(path, **sample)
        folder = os.path.join(self.tmp, "ob_in_cam")
        os.mkdir(folder)
        for i in range(n):
            np.savetxt(os.path.join(folder, "%06d.txt" % i), np.eye(4))
        service = RefineService(self, self.tmp).start()
        result = run_adapter("hamer", path, "--endpoint", service.input, "--object", "box",
                             "--object-poses", folder, "--object-mesh", self.box)
        self.assertEqual(result.returncode, 0, result.stderr)
        replies = service.refined(n)
        self.assertAnswered(replies, "hamer/right", n)
        self.assertEqual([r["t_ns"] for r in replies], list(sample["t_ns"]))
        # The refined hand is the tracker's, corrected: near HaMeR's cam_t (MANO's trans).
        np.testing.assert_allclose(replies[-1]["hand"]["trans"], sample["pred_cam_t_full"][-1],
                                   atol=0.03)

    def test_hamer_per_frame_files_with_a_right_and_a_left_hand(self):
        n = 6
        sample = adapter_helpers.hamer_sample(n)
        folder = os.path.join(self.tmp, "frames")
        os.mkdir(folder)
        for i in range(n):  # each image's file: its two hands, the left one mirrored
            two = {k: np.stack([v[i], v[i]]).tolist() for k, v in sample.items()}
            two["is_right"] = [1, 0]
            two["pred_cam_t_full"][1][0] *= -1
            with open(os.path.join(folder, "%05d.json" % i), "w") as out:
                json.dump(two, out)
        service = RefineService(self, self.tmp).start()
        result = run_adapter("hamer", folder, "--rate", 30, "--endpoint", service.input)
        self.assertEqual(result.returncode, 0, result.stderr)
        self.assertIn("hamer/left: %d, hamer/right: %d" % (n, n), result.stdout)
        replies = service.refined(2 * n)
        for side in ("right", "left"):
            mine = [r for r in replies if r["stream"] == "hamer/" + side]
            self.assertEqual([r["seq"] for r in mine], list(range(n)))
            self.assertEqual({r["hand"]["side"] for r in mine}, {side})
        left = [r for r in replies if r["stream"] == "hamer/left"]
        # the left hand is the right one mirrored: its wrist at x -> -x, within the smoothing
        np.testing.assert_allclose(left[-1]["hand"]["trans"],
                                   sample["pred_cam_t_full"][-1] * [-1, 1, 1], atol=0.03)

    def test_an_adapter_that_binds_for_a_refine_that_connects(self):
        n = 4
        path = os.path.join(self.tmp, "hamer.json")
        with open(path, "w") as out:
            json.dump({k: v.tolist() for k, v in adapter_helpers.hamer_sample(n).items()}, out)
        service = RefineService(self, self.tmp, input_bind=False).start()
        result = run_adapter("hamer", path, "--endpoint", service.input, "--bind", "--rate", 60,
                             "--stream", "cam1")
        self.assertEqual(result.returncode, 0, result.stderr)
        replies = service.refined(n)
        self.assertEqual([r["seq"] for r in replies], list(range(n)))
        # No object: the hand passes through, smoothed.
        self.assertEqual({(r["stream"], r["status"]) for r in replies},
                         {("cam1/right", "passthrough")})

    def test_a_dataset_capture_scored_by_eval_and_played_by_replay(self):
        n = 12
        poses = [adapter_helpers.hand_pose(t) for t in range(n)]
        capture = os.path.join(self.tmp, "capture.npz")
        np.savez(capture, pose=np.stack([p for p, _ in poses]), betas=np.zeros(10),
                 trans=np.stack([t for _, t in poses]), obj_T=np.tile(np.eye(4), (n, 1, 1)),
                 fps=30.0)
        os.mkdir(os.path.join(self.tmp, "mine"))
        recording = os.path.join(self.tmp, "mine", "capture.tochrec")
        result = run_adapter("dataset", capture, "--out", recording, "--object-mesh", self.box,
                             "--object", "box", "--noise-trans-m", 0.005, "--seed", 1)
        self.assertEqual(result.returncode, 0, result.stderr)

        report = os.path.join(self.tmp, "eval.json")
        evaluation = subprocess.run([loopback.TOCH, "eval", "--recordings", recording, "--json",
                                     report], capture_output=True, text=True,
                                    timeout=loopback.TIMEOUT_S, cwd=helpers.REPO)
        self.assertEqual(evaluation.returncode, 0, evaluation.stdout + evaluation.stderr)
        with open(report) as stream:
            sets = json.load(stream)["sets"]
        self.assertEqual(list(sets), ["gaussian"])  # the header's noise set
        # The noisy stream is the clean one plus 5 mm per axis: about 8 mm per keypoint.
        self.assertTrue(5.0 < sets["gaussian"]["raw"]["mpjpe_mm"] < 12.0, sets["gaussian"]["raw"])
        self.assertIn("stream", sets["gaussian"])

        frames, refined = loopback.run_through_refine(
            self, self.tmp, recording, "capture", ["box=" + os.path.join(self.tmp, "mine",
                                                                         "capture.ply")])
        self.assertEqual(len(frames), n)
        self.assertEqual(len(refined), n)
        seqs = [msgpack.unpackb(m["payload"])["seq"] for m in refined]
        self.assertEqual(seqs, list(range(n)))


def posed_keypoints(n):
    """MANO-ordered keypoints (n, 21, 3) of the embedded hand posed by adapter_helpers.hand_pose:
    a hand beside the box."""
    model = tochhand.read(DEFAULT_HAND)
    out = []
    for t in range(n):
        pose, trans = adapter_helpers.hand_pose(t)
        out.append(tochhand.pose(model, pose, np.zeros(10), trans)[1])
    return np.stack(out)


def wrist_lag_frames(reference, delayed, max_lag=10):
    """The shift, in frames, that best aligns the wrist velocities of `delayed` to those of
    `reference` (the peak of their cross-correlation; positive: `delayed` trails)."""
    a = np.diff(reference[:, 0], axis=0)
    b = np.diff(delayed[:, 0], axis=0)
    n = len(a)
    best, best_lag = -np.inf, 0
    for lag in range(-max_lag, max_lag + 1):
        c = np.sum(a[max(0, -lag):n - max(0, lag)] * b[max(0, lag):n - max(0, -lag)])
        if c > best:
            best, best_lag = c, lag
    return best_lag


class KeypointRefineTest(unittest.TestCase):
    def setUp(self):
        if not os.path.exists(loopback.WEIGHTS):
            self.fail("the shipped streaming model is missing: %s" % loopback.WEIGHTS)
        tmp = tempfile.TemporaryDirectory()
        self.addCleanup(tmp.cleanup)
        self.tmp = tmp.name
        self.box = adapter_helpers.write_box_ply(os.path.join(self.tmp, "box.ply"))

    def assertRefinedKeypoints(self, replies, stream, count, statuses):
        self.assertEqual([r["seq"] for r in replies], list(range(count)))
        self.assertTrue(all(r["stream"] == stream for r in replies))
        self.assertTrue({r["status"] for r in replies} <= statuses, [r["status"] for r in replies])
        for r in replies:
            self.assertEqual(np.shape(r["hand"]["keypoints"]), (21, 3))

    def test_a_leap_recording_passes_through(self):
        t_ns, keypoints = leap_data.load("wave")
        service = RefineService(self, self.tmp).start()
        result = run_adapter("leap", leap_data.path("wave"), "--endpoint", service.input)
        self.assertEqual(result.returncode, 0, result.stderr)
        replies = service.refined(len(t_ns))
        self.assertRefinedKeypoints(replies, "leap/right", len(t_ns), {"passthrough"})
        self.assertEqual([r["t_ns"] for r in replies], list(t_ns))
        # No object: the tracker's hand, smoothed: within a few centimetres of Leap's.
        error = np.linalg.norm(np.array([r["hand"]["keypoints"] for r in replies]) - keypoints,
                               axis=2)
        self.assertLess(np.median(error), 0.03)

    def test_a_real_free_hand_is_neither_moved_nor_lagged_by_the_shipped_smoothing(self):
        # Each Leap recording through configs/live.yaml as shipped, and with its smoothing off:
        # with no object, the smoothing alone tells the two apart.
        for name in leap_data.NAMES:
            t_ns, _ = leap_data.load(name)
            answers = []
            for smoothing in (True, False):
                service = RefineService(self, self.tmp, live=True, smoothing=smoothing).start()
                result = run_adapter("leap", leap_data.path(name), "--endpoint", service.input,
                                     "--rate", 500)
                self.assertEqual(result.returncode, 0, result.stderr)
                replies = service.refined(len(t_ns))
                self.assertRefinedKeypoints(replies, "leap/right", len(t_ns), {"passthrough"})
                answers.append(np.array([r["hand"]["keypoints"] for r in replies]))
                service.stop()
            smoothed, unsmoothed = answers
            deviation_mm = 1e3 * np.linalg.norm(smoothed - unsmoothed, axis=2)
            self.assertLessEqual(np.percentile(deviation_mm, 99), 1.0, name)
            self.assertGreater(deviation_mm.max(), 0.0, name)  # the smoothing did run
            self.assertEqual(wrist_lag_frames(unsmoothed, smoothed), 0, name)

    def test_mediapipe_landmarks_beside_an_object(self):
        n = 8
        keypoints = posed_keypoints(n)[:, MEDIAPIPE_FROM_MANO]
        centre = keypoints.mean(axis=1, keepdims=True)
        frames = [{"timestamp_ms": 33.0 * i, "hands": [{
            "handedness": "Right", "score": 0.9,
            "world_landmarks": (keypoints[i] - centre[i]).tolist()}]} for i in range(n)]
        path = os.path.join(self.tmp, "mp.json")
        with open(path, "w") as out:
            json.dump(frames, out)
        poses = adapter_helpers.object_poses_json(os.path.join(self.tmp, "p.json"), n)
        service = RefineService(self, self.tmp).start()
        # The wrist held where the first frame has it: the hand stays beside the box.
        result = run_adapter("mediapipe", path, "--endpoint", service.input, "--wrist-position",
                             *("%.6f" % x for x in keypoints[0, 0]), "--object", "box", "--object-poses", poses,
                             "--object-mesh", self.box)
        self.assertEqual(result.returncode, 0, result.stderr)
        replies = service.refined(n)
        self.assertRefinedKeypoints(replies, "mediapipe/right", n,
                                    {"passthrough", "refined", "degraded"})
        self.assertIn("refined", [r["status"] for r in replies])
        np.testing.assert_allclose(replies[-1]["hand"]["keypoints"][0], keypoints[0, 0],
                                   atol=0.03)

    def test_keypoints_csv_in_millimetres(self):
        n = 8
        keypoints = posed_keypoints(n) * 1000.0
        path = os.path.join(self.tmp, "k.csv")
        with open(path, "w") as out:
            for i in range(n):
                out.write(",".join(["%r" % (i / 30.0)] + ["%r" % x for x in keypoints[i].ravel()])
                          + "\n")
        poses = adapter_helpers.object_poses_json(os.path.join(self.tmp, "p.json"), n)
        service = RefineService(self, self.tmp, objects=["box=" + self.box]).start()
        result = run_adapter("keypoints_csv", path, "--units", "mm", "--endpoint", service.input,
                             "--object", "box", "--object-poses", poses)
        self.assertEqual(result.returncode, 0, result.stderr)
        replies = service.refined(n)
        self.assertRefinedKeypoints(replies, "keypoints/right", n,
                                    {"passthrough", "refined", "degraded"})
        self.assertIn("refined", [r["status"] for r in replies])


if __name__ == "__main__":
    unittest.main()
