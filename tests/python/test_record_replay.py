"""`toch record` and `toch replay` end to end, as separate processes over loopback ZeroMQ.

A recording from `toch synth` is replayed into `toch refine` while `toch record` captures both
the tracked frames and the refined stream. The captured frames, replayed into a fresh
`toch refine`, give the same refined stream: a live run's capture reproduces it. The recording
also plays straight onto a subscriber, once and looped; and `toch record` keeps capturing across
a publisher that is stopped and started again on the same endpoint.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest

import msgpack
import zmq

import helpers
import loopback
from loopback import TIMEOUT_S, TOCH

SYNTH_TINY = os.path.join(helpers.REPO, "configs", "synth_tiny.yaml")


class RecordReplayTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="toch-record-")
        data = os.path.join(cls.tmp, "data")
        subprocess.run([TOCH, "synth", "--config", SYNTH_TINY, "--out", data], check=True,
                       capture_output=True, timeout=TIMEOUT_S)
        with open(os.path.join(data, "manifest.json")) as stream:
            manifest = json.load(stream)
        test_dir = os.path.join(data, "test", "B")
        cls.recording = os.path.join(test_dir, sorted(os.listdir(test_dir))[0])
        cls.objects = ["%s=%s" % (o["id"], os.path.join(data, o["mesh"]))
                       for o in manifest["objects"] if o["split"] == "test"]

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def run_through_refine(self, source, name):
        # Replay's policy: every frame answered, in order, however busy the machine.
        return loopback.run_through_refine(self, self.tmp, source, name, self.objects,
                                           extra_args=("--queue", "all"))

    def test_a_captured_live_run_replays_to_the_same_refined_stream(self):
        frames, refined = self.run_through_refine(self.recording, "first")
        self.assertGreater(len(frames), 30)
        self.assertEqual(len(refined), len(frames))  # one answer per frame
        seqs = [msgpack.unpackb(m["payload"])["seq"] for m in frames]
        self.assertEqual(seqs, sorted(seqs))
        self.assertTrue(all(m["topic"] == "frame" for m in frames))
        self.assertEqual([m["recv_ns"] for m in frames], sorted(m["recv_ns"] for m in frames))

        replayed_frames, replayed = self.run_through_refine(
            os.path.join(self.tmp, "first-frames.tochcap"), "second")
        self.assertEqual([m["payload"] for m in replayed_frames], [m["payload"] for m in frames])

        def answers(messages):
            out = []
            for m in messages:
                r = msgpack.unpackb(m["payload"])
                out.append((r["seq"], r["status"], r["hand"], r["contact"]))
            return out

        self.assertEqual(answers(replayed), answers(refined))
        statuses = {status for _, status, _, _ in answers(refined)}
        self.assertIn("refined", statuses)

    def play_onto_subscriber(self, extra_args, enough):
        """Runs `toch replay` on the recording with `extra_args` and takes its `frame`s from a
        subscriber until the replayer exits or `enough` of them have come (then it is stopped
        with Ctrl-C). Returns the decoded frames and the replayer's stdout."""
        endpoint = "tcp://127.0.0.1:%d" % loopback.free_port()
        context = zmq.Context.instance()
        sub = context.socket(zmq.SUB)
        sub.setsockopt(zmq.SUBSCRIBE, b"frame")
        sub.setsockopt(zmq.LINGER, 0)
        sub.connect(endpoint)
        replay = subprocess.Popen(
            [TOCH, "replay", self.recording, "--pub", endpoint,
             "--wait-ms", str(loopback.JOIN_WAIT_MS)] + extra_args,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        frames = []
        deadline = time.monotonic() + TIMEOUT_S
        try:
            while len(frames) < enough and time.monotonic() < deadline:
                if sub.poll(200):
                    topic, payload = sub.recv_multipart()
                    self.assertEqual(topic, b"frame")
                    frames.append(msgpack.unpackb(payload, raw=False))
                elif replay.poll() is not None:
                    break
            if replay.poll() is None:
                replay.send_signal(signal.SIGINT)
            out, err = replay.communicate(timeout=TIMEOUT_S)
        finally:
            if replay.poll() is None:
                replay.kill()
            sub.close()
        self.assertEqual(replay.returncode, 0, err)
        return frames, out

    def test_a_synth_recording_plays_directly_as_its_noisy_frames(self):
        _, _, noisy = loopback.read_recording(self.recording)
        self.assertGreater(len(noisy), 30)
        frames, out = self.play_onto_subscriber(["--speed", "4"], len(noisy))
        # The tracked stream as recorded. The player decodes and re-encodes each frame, and the
        # codec divides a quaternion by its norm (docs/PROTOCOL.md): the object's rotation may
        # move by a rounding error, the rest is exact.
        def without_rotation(frame):
            return dict(frame, obj={k: v for k, v in frame["obj"].items() if k != "q_wxyz"})

        self.assertEqual([without_rotation(f) for f in frames],
                         [without_rotation(f) for f in noisy])
        for sent, recorded in zip(frames, noisy):
            for a, b in zip(sent["obj"]["q_wxyz"], recorded["obj"]["q_wxyz"]):
                self.assertAlmostEqual(a, b, places=14)
        self.assertIn("replay: sent %d messages; send time after due" % len(noisy), out)

        # Looped, the passes carry on one stream: seq and t_ns continue across each wrap.
        report = os.path.join(self.tmp, "timing.json")
        looped, _ = self.play_onto_subscriber(
            ["--speed", "8", "--loop", "--timing-report", report], 2 * len(noisy) + 5)
        self.assertEqual(len(looped), 2 * len(noisy) + 5)
        seqs = [f["seq"] for f in looped]
        self.assertEqual(seqs, list(range(seqs[0], seqs[0] + len(seqs))))
        times = [f["t_ns"] for f in looped]
        self.assertTrue(all(b > a for a, b in zip(times, times[1:])))
        period = noisy[1]["t_ns"] - noisy[0]["t_ns"]
        wrap = times[len(noisy)] - times[len(noisy) - 1]
        self.assertLessEqual(abs(wrap - period), 1, (wrap, period))
        self.assertEqual(looped[len(noisy)]["hand"], noisy[0]["hand"])
        with open(report) as stream:
            timing = json.load(stream)
        self.assertGreaterEqual(timing["sent"], len(looped))
        self.assertEqual(timing["send_error_ms"]["count"], timing["sent"])
        self.assertGreaterEqual(timing["send_error_ms"]["p50_ms"], 0.0)
        self.assertLessEqual(timing["send_error_ms"]["p99_ms"], timing["send_error_ms"]["max_ms"])


# A tracker's publisher: binds `endpoint` (retrying while the port is still held by the run
# before), says so, then sends `frame`s `<tag>-0`, `<tag>-1`, ... every 5 ms until killed.
PUBLISHER = """
import sys, time, zmq
endpoint, tag = sys.argv[1], sys.argv[2]
pub = zmq.Context().socket(zmq.PUB)
deadline = time.monotonic() + 30
while True:
    try:
        pub.bind(endpoint)
        break
    except zmq.ZMQError:
        if time.monotonic() > deadline:
            raise
        time.sleep(0.05)
print("bound", flush=True)
n = 0
while True:
    pub.send_multipart([b"frame", b"%s-%d" % (tag.encode(), n)])
    n += 1
    time.sleep(0.005)
"""


class RecordAcrossPublisherRestartTest(unittest.TestCase):
    MESSAGES_PER_RUN = 20

    def setUp(self):
        self.tmp = tempfile.mkdtemp(prefix="toch-record-restart-")

    def tearDown(self):
        shutil.rmtree(self.tmp, ignore_errors=True)

    def captured(self, path):
        """The messages the recorder has flushed so far (none before it created the file)."""
        try:
            return loopback.read_capture(path)
        except (FileNotFoundError, AssertionError):  # not created yet, or a record being written
            return []

    def publish_until_captured(self, endpoint, tag, path):
        """Runs a publisher process until the capture holds MESSAGES_PER_RUN of its messages,
        then kills it."""
        publisher = subprocess.Popen([sys.executable, "-c", PUBLISHER, endpoint, tag],
                                     stdout=subprocess.PIPE, text=True)
        try:
            self.assertEqual(publisher.stdout.readline().strip(), "bound")
            deadline = time.monotonic() + TIMEOUT_S
            while time.monotonic() < deadline:
                ours = [m for m in self.captured(path)
                        if m["payload"].startswith(tag.encode() + b"-")]
                if len(ours) >= self.MESSAGES_PER_RUN:
                    break
                time.sleep(0.05)
        finally:
            publisher.kill()
            publisher.communicate(timeout=TIMEOUT_S)

    def test_the_capture_holds_both_runs_of_a_restarted_publisher(self):
        endpoint = "tcp://127.0.0.1:%d" % loopback.free_port()
        path = os.path.join(self.tmp, "restart.tochcap")
        recorder = subprocess.Popen([TOCH, "record", "--sub", endpoint, "--out", path,
                                     "--topics", "frame"], stdout=subprocess.PIPE, text=True)
        try:
            self.assertIn("toch record:", recorder.stdout.readline())
            self.publish_until_captured(endpoint, "first", path)
            time.sleep(1.0)  # the publisher is gone; the recorder waits on
            self.assertIsNone(recorder.poll(), "toch record exited with its publisher")
            self.publish_until_captured(endpoint, "second", path)
        finally:
            recorder.send_signal(signal.SIGTERM)
            out, _ = recorder.communicate(timeout=TIMEOUT_S)
        self.assertEqual(recorder.returncode, 0, out)

        messages = loopback.read_capture(path)
        self.assertIn("record: %d messages" % len(messages), out)
        self.assertTrue(all(m["topic"] == "frame" for m in messages))
        runs = [m["payload"].decode().split("-") for m in messages]
        tags = [tag for tag, _ in runs]
        # Every message of the first run comes before every message of the second.
        self.assertEqual(tags, sorted(tags, key=["first", "second"].index))
        for tag in ("first", "second"):
            numbers = [int(n) for t, n in runs if t == tag]
            self.assertGreaterEqual(len(numbers), self.MESSAGES_PER_RUN, tag)
            # Each run's messages from when the recorder joined it, none lost after that.
            self.assertEqual(numbers, list(range(numbers[0], numbers[0] + len(numbers))), tag)
        recv = [m["recv_ns"] for m in messages]
        self.assertEqual(recv, sorted(recv))


if __name__ == "__main__":
    unittest.main()
