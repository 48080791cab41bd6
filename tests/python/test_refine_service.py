"""`toch refine` end to end over real ZeroMQ sockets on loopback, driven by clients/toch_client.py.

The service runs as a subprocess with the shipped streaming model; the test is the tracker.
"""

import collections
import os
import subprocess
import tempfile
import time
import unittest

import msgpack

from service_process import (BOX_FACES, BOX_VERTICES, FRAME_NS, READY_TIMEOUT_S, TOCH, WEIGHTS,
                             TochClient, confirm_object, hand)

NUM_FRAMES = 12
REPLY_TIMEOUT_MS = 5000


class RefineServiceTest(unittest.TestCase):
    def setUp(self):
        if not os.path.exists(WEIGHTS):
            self.fail("the shipped streaming model is missing: %s" % WEIGHTS)
        self.tmp = tempfile.TemporaryDirectory()
        self.addCleanup(self.tmp.cleanup)
        self.client = TochClient("tcp://127.0.0.1:*", "tcp://127.0.0.1:*", bind_frames=True,
                                 bind_refined=True)
        self.addCleanup(self.client.close)
        self.rejected = collections.Counter()
        config = os.path.join(self.tmp.name, "live.yaml")
        with open(config, "w") as out:
            out.write("input: {endpoint: '%s', bind: false}\n" % self.client.frames_endpoint)
            out.write("output: {endpoint: '%s', bind: false}\n" % self.client.refined_endpoint)
            out.write("stats_interval_s: 0.2\nmodel: {streaming: '%s'}\n" % WEIGHTS)
            # A fit budget that never binds: a loaded host must not turn a frame degraded.
            out.write("fitter: {time_budget_ms: 60000.0}\n")
        self.service = subprocess.Popen([TOCH, "refine", "--config", config, "--idle-exit-s", "5"],
                                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.addCleanup(self.stop_service)
        # Subscribed and publishing: from here on no frame is lost to the slow joiner.
        self.ready = self.client.wait_ready(READY_TIMEOUT_S)

    def stop_service(self):
        if self.service.poll() is None:
            self.service.terminate()
            self.service.wait(timeout=10)

    def next_message(self, topic, min_seq=None):
        """The next message of `topic`; for `refined`, the next with seq >= min_seq (the
        earlier answers may still be queued). The rejections of every `stats`
        message seen on the way are added to `self.rejected`."""
        deadline = time.time() + REPLY_TIMEOUT_MS / 1000
        while time.time() < deadline:
            reply = self.client.receive(timeout_ms=100)
            if reply and reply[0] == "stats":
                self.rejected.update(reply[1].get("rejected", {}))
            if reply and reply[0] == topic and (min_seq is None or reply[1]["seq"] >= min_seq):
                return reply[1]
        self.fail("no %s message within %d ms" % (topic, REPLY_TIMEOUT_MS))

    def rejections(self, count):
        """The rejections counted so far, once there are `count` of them (or the time is up)."""
        deadline = time.time() + REPLY_TIMEOUT_MS / 1000
        while time.time() < deadline and sum(self.rejected.values()) < count:
            self.next_message("stats")
        return dict(self.rejected)

    def join_with_the_box(self):
        """Registers the box and sends frame 0 of `cam0/right` once; returns the answer."""
        self.client.register_object("box", BOX_VERTICES, BOX_FACES)
        confirm_object(self.client, "box")
        self.client.send_frame("cam0/right", 0, 0, hand(0), "box", (1, 0, 0, 0), (0, 0, 0))
        return ("refined", self.next_message("refined"))

    def test_frames_in_refined_frames_out_with_stats_and_rejections(self):
        self.assertEqual(self.ready["shard"], [0, 1])
        self.assertEqual(self.ready["queue_policy"], "latest")
        reply = self.join_with_the_box()
        self.assertEqual(reply[1]["stream"], "cam0/right")
        self.assertEqual(reply[1]["reason"], "warmup")

        statuses = []
        for t in range(1, NUM_FRAMES):
            self.client.send_frame("cam0/right", t, t * FRAME_NS, hand(t), "box", (1, 0, 0, 0),
                                   (0, 0, 0))
            refined = self.next_message("refined", min_seq=1)
            self.assertEqual(refined["seq"], t)
            self.assertEqual(refined["t_ns"], t * FRAME_NS)
            self.assertEqual(len(refined["hand"]["pose"]), 48)
            self.assertGreater(refined["lat_ns"]["total"], 0)
            self.assertGreaterEqual(refined["lat_ns"]["total"],
                                    refined["lat_ns"]["decode"] + refined["lat_ns"]["queue"])
            statuses.append(refined["status"])
        self.assertIn(statuses[-1], ("refined", "degraded"))

        # A malformed frame is rejected and counted; the stream goes on.
        bad = {"v": 1, "stream": "cam0/right", "seq": 99, "t_ns": 99, "hand": {"side": "up"}}
        self.client.pub.send_multipart([b"frame", msgpack.packb(bad, use_bin_type=True)])
        self.client.send_frame("cam0/right", NUM_FRAMES, NUM_FRAMES * FRAME_NS, hand(NUM_FRAMES),
                               "box", (1, 0, 0, 0), (0, 0, 0))
        self.assertEqual(self.next_message("refined", min_seq=1)["seq"], NUM_FRAMES)
        rejected = self.rejections(1)
        self.assertEqual(sum(rejected.values()), 1, rejected)

    def test_a_hand_a_world_away_is_rejected_and_the_stream_goes_on(self):
        self.join_with_the_box()
        # Mixed 1:1 with valid frames: finite frames with the hand or the object 1e20 m away.
        statuses = []
        for t in range(1, NUM_FRAMES):
            far = hand(t)
            far["trans"] = [1e20, 0.0, 0.0]
            self.client.send_frame("cam0/right", 1000 + t, t * FRAME_NS, far, "box",
                                   (1, 0, 0, 0), (0, 0, 0))
            self.client.send_frame("cam0/right", 2000 + t, t * FRAME_NS, hand(t), "box",
                                   (1, 0, 0, 0), (0, 0, 1e20))
            self.client.send_frame("cam0/right", t, t * FRAME_NS, hand(t), "box", (1, 0, 0, 0),
                                   (0, 0, 0))
            refined = self.next_message("refined", min_seq=1)
            self.assertEqual(refined["seq"], t)  # the absurd frames got no answer
            statuses.append(refined["status"])
        # The absurd frames never reached the stream's filters: it goes on being refined.
        self.assertEqual(statuses[-1], "refined", statuses)
        self.assertEqual(self.rejections(2 * (NUM_FRAMES - 1)),
                         {"out_of_range": 2 * (NUM_FRAMES - 1)})
        self.assertIsNone(self.service.poll())

    def test_frames_without_a_known_object_pass_through_smoothed(self):
        self.client.send_frame("free/right", 0, 0, hand(0))  # no object at all
        reply = self.next_message("refined")
        self.assertEqual(reply["status"], "passthrough")
        self.assertEqual(reply["reason"], "no_object")

        for t in range(1, NUM_FRAMES):
            if t % 2:
                self.client.send_frame("free/right", t, t * FRAME_NS, hand(t))
            else:
                self.client.send_frame("free/right", t, t * FRAME_NS, hand(t), "ghost",
                                       (1, 0, 0, 0), (0, 0, 0))
            refined = self.next_message("refined", min_seq=1)
            self.assertEqual(refined["seq"], t)
            self.assertEqual(refined["status"], "passthrough")
            self.assertEqual(refined["reason"], "no_object" if t % 2 else "unknown_object")
            # Smoothed, so it lags the moving tracker a little, but it moves with it.
            self.assertAlmostEqual(refined["hand"]["trans"][0], hand(t)["trans"][0], places=6)
            self.assertLess(abs(refined["hand"]["trans"][1] - hand(t)["trans"][1]), 0.01)
            self.assertGreater(refined["hand"]["trans"][1], hand(0)["trans"][1])
            self.assertEqual(refined["contact"]["n"], 0)

        # A sheet registered as an object encloses no volume: refused, counted as bad_object.
        self.client.register_object("card", [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], [[0, 1, 2]])
        # A non-rigid object matrix is rejected, counted under its reason; the stream goes on.
        scaled = [[1.5, 0, 0, 0], [0, 1.5, 0, 0], [0, 0, 1.5, 0], [0, 0, 0, 1]]
        self.client.send_frame("free/right", 90, 90 * FRAME_NS, hand(90), "ghost", T=scaled)
        self.client.send_frame("free/right", 91, 91 * FRAME_NS, hand(91), "ghost",
                               T=[[1, 0, 0, 0.1], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
        self.assertEqual(self.next_message("refined", min_seq=90)["seq"], 91)
        self.assertEqual(self.rejections(2), {"not_rigid": 1, "bad_object": 1})
        # The unknown object is named once in the log, with how to register it.
        self.stop_service()
        log = self.service.stdout.read()
        self.assertEqual(log.count("unknown object 'ghost'"), 1, log)
        self.assertIn("register its mesh with --object ghost=PATH", log)


if __name__ == "__main__":
    unittest.main()
