"""Two `toch refine` processes share four streams by stream id (docs/DEPLOY.md).

Both subscribe to the one tracker and publish to the one consumer; each serves the streams of its
shard, so every stream's window lives on one process. Every stream's output comes back complete
and in order, each from one process only.
"""

import collections
import os
import subprocess
import tempfile
import time
import unittest

import msgpack
import zmq

from service_process import (BOX_FACES, BOX_VERTICES, FRAME_NS, READY_TIMEOUT_S, TOCH, WEIGHTS,
                             TochClient, hand)

STREAMS = ["cam0/right", "cam0/left", "cam1/right", "cam1/left"]
FRAMES = 20
WORKERS = 2


class ScaleOutTest(unittest.TestCase):
    def setUp(self):
        tmp = tempfile.TemporaryDirectory()
        self.addCleanup(tmp.cleanup)
        self.client = TochClient("tcp://127.0.0.1:*", "tcp://127.0.0.1:*", bind_frames=True,
                                 bind_refined=True)
        self.addCleanup(self.client.close)
        # Every subscription reaches the tracker, so that it sees both workers join.
        self.client.pub.setsockopt(zmq.XPUB_VERBOSE, 1)
        # The box is registered at start (objects:), so that every worker knows it before it is
        # ready: this test is about the shards, not about in-band registration.
        box = os.path.join(tmp.name, "box.obj")
        with open(box, "w") as out:
            out.writelines("v %g %g %g\n" % tuple(v) for v in BOX_VERTICES)
            out.writelines("f %d %d %d\n" % tuple(i + 1 for i in f) for f in BOX_FACES)
        self.workers = []
        for index in range(WORKERS):
            config = os.path.join(tmp.name, "worker%d.yaml" % index)
            with open(config, "w") as out:
                out.write("input: {endpoint: '%s', bind: false}\n" % self.client.frames_endpoint)
                out.write("output: {endpoint: '%s', bind: false}\n"
                          % self.client.refined_endpoint)
                out.write("stats_interval_s: 0.2\nmodel: {streaming: '%s'}\n" % WEIGHTS)
                out.write("fitter: {time_budget_ms: 60000.0}\nobjects: {box: '%s'}\n" % box)
                out.write("service: {queue: all, workers: 1, shard: {index: %d, count: %d}}\n"
                          % (index, WORKERS))
            worker = subprocess.Popen([TOCH, "refine", "--config", config], text=True,
                                      stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
            self.workers.append(worker)
            self.addCleanup(self.stop, worker)

    def stop(self, worker):
        if worker.poll() is None:
            worker.terminate()
        worker.communicate(timeout=30)

    def wait_for_both(self):
        """Until both workers subscribed to `frame` and `object` and both `ready` messages came
        through."""
        subscriptions, instances = collections.Counter(), {}
        deadline = time.monotonic() + READY_TIMEOUT_S
        while (min(subscriptions[b"frame"], subscriptions[b"object"]) < WORKERS or
               len(instances) < WORKERS):
            self.assertLess(time.monotonic(), deadline, "the workers never became ready")
            while self.client.pub.poll(0):
                event = self.client.pub.recv()
                if event[:1] == b"\x01":
                    subscriptions[event[1:]] += 1
            if self.client.sub.poll(50):
                topic, payload = self.client.sub.recv_multipart()
                if topic == b"ready":
                    ready = msgpack.unpackb(payload, raw=False)
                    instances[ready["instance"]] = ready["shard"]
        self.assertEqual(sorted(instances.values()), [[i, WORKERS] for i in range(WORKERS)])

    def test_two_workers_serve_four_streams_each_complete_and_in_order(self):
        self.wait_for_both()
        for t in range(FRAMES):
            for stream in STREAMS:
                h = hand(t)
                h["side"] = "left" if stream.endswith("left") else "right"
                self.client.send_frame(stream, t, t * FRAME_NS, h, "box")
        answers = collections.defaultdict(list)
        deadline = time.monotonic() + 120
        while sum(len(a) for a in answers.values()) < FRAMES * len(STREAMS):
            self.assertLess(time.monotonic(), deadline, {s: len(a) for s, a in answers.items()})
            reply = self.client.receive(timeout_ms=100)
            if reply and reply[0] == "refined":
                answers[reply[1]["stream"]].append(reply[1])
        time.sleep(0.5)  # no second answer to any frame
        while True:
            reply = self.client.receive(timeout_ms=100)
            if reply is None:
                break
            self.assertNotEqual(reply[0], "refined", "a frame was answered twice")
        for stream in STREAMS:
            self.assertEqual([m["seq"] for m in answers[stream]], list(range(FRAMES)), stream)
            self.assertEqual(answers[stream][-1]["status"], "refined",
                             (stream, [(m["seq"], m["status"], m.get("reason")) for m in answers[stream]]))
        # Each process served exactly the streams of its shard.
        shards = [stream_hash(stream) % WORKERS for stream in STREAMS]
        self.assertEqual(sorted(set(shards)), list(range(WORKERS)))  # both have some
        for index, worker in enumerate(self.workers):
            self.assertIsNone(worker.poll())
            worker.terminate()
            log, _ = worker.communicate(timeout=30)
            self.assertEqual(worker.returncode, 0, log)
            self.assertIn("toch refine: %d frames over %d streams"
                          % (FRAMES * shards.count(index), shards.count(index)), log)


def stream_hash(stream):
    """FNV-1a, 64 bits, of the id's bytes: the service's shard key (service/stream_shard.h)."""
    h = 0xcbf29ce484222325
    for byte in stream.encode():
        h = ((h ^ byte) * 0x100000001b3) & 0xFFFFFFFFFFFFFFFF
    return h


if __name__ == "__main__":
    unittest.main()
