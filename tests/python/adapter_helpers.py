"""What the adapters' tests share: the adapters on the import path, a box mesh, sample inputs
made here, and the runs of an adapter as a user runs it."""

import json
import os
import subprocess
import sys
import threading
import time

import msgpack
import numpy as np
import zmq
from scipy.spatial.transform import Rotation

import helpers
import loopback

ADAPTERS = os.path.join(helpers.REPO, "clients", "adapters")
if ADAPTERS not in sys.path:
    sys.path.insert(0, ADAPTERS)
PYTHON = "/usr/bin/python3"
ADAPTER_TIMEOUT_S = 120

# A closed 6 cm box at the object's origin, faces counter-clockwise seen from outside.
BOX_VERTICES = np.array([[sx * 0.03, sy * 0.03, sz * 0.03] for sz in (-1, 1) for sy in (-1, 1)
                         for sx in (-1, 1)])
BOX_FACES = np.array([[0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5], [0, 1, 5], [0, 5, 4],
                      [2, 6, 7], [2, 7, 3], [0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6]])


def write_box_ply(path):
    with open(path, "w") as out:
        out.write("ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\n"
                  "property float z\nelement face 12\nproperty list uchar int vertex_indices\n"
                  "end_header\n")
        for v in BOX_VERTICES:
            out.write("%g %g %g\n" % tuple(v))
        for f in BOX_FACES:
            out.write("3 %d %d %d\n" % tuple(f))
    return path


def hand_pose(t):
    """A right hand beside the box (the embedded hand's wrist is its origin: J_0 = 0), its
    middle finger flexing with t: (pose (48,), trans (3,))."""
    pose = np.zeros(48)
    pose[3 * 2 + 2] = 0.3 + 0.01 * t
    return pose, np.array([0.09, 0.045 + 0.001 * t, 0.0])


def hamer_sample(n):
    """HaMeR's output for n frames of `hand_pose`: global_orient (n, 1, 3, 3), hand_pose
    (n, 15, 3, 3), betas (n, 10), pred_cam_t_full (n, 3)."""
    rotations = np.stack([Rotation.from_rotvec(hand_pose(t)[0].reshape(16, 3)).as_matrix()
                          for t in range(n)])
    return {"global_orient": rotations[:, :1], "hand_pose": rotations[:, 1:],
            "betas": np.zeros((n, 10)), "pred_cam_t_full": np.stack([hand_pose(t)[1]
                                                                     for t in range(n)])}


def object_poses_json(path, n):
    """n identity object poses, as one JSON list of 4x4."""
    with open(path, "w") as out:
        json.dump([np.eye(4).tolist()] * n, out)
    return path


def run_adapter(name, *args, timeout=ADAPTER_TIMEOUT_S):
    """Runs clients/adapters/NAME.py with `args`; the CompletedProcess."""
    return subprocess.run([PYTHON, os.path.join(ADAPTERS, name + ".py")] + [str(a) for a in args],
                          capture_output=True, text=True, timeout=timeout)


class RefineService:
    """A `toch refine` that binds its input (where the adapter connects; `input_bind` False:
    connects to it, where an adapter run with --bind binds) and its output, with a subscriber to its output that has joined (a `stats` message came) before `start` returns.

        service = RefineService(test, tmp, objects=["box=/path/box.ply"])
        service.start()
        run_adapter("hamer", ..., "--endpoint", service.input)
        refined = service.refined(count)
    """

    STATS_INTERVAL_S = 0.2
    READY_TIMEOUT_S = 120
    REPLY_TIMEOUT_S = 300

    def __init__(self, test, tmp, objects=(), input_bind=True, live=False, smoothing=True):
        """`live`: the settings of configs/live.yaml (otherwise the defaults), with `smoothing`
        switched off when false; the fit budget never binds in either."""
        self.test, self.tmp, self.objects, self.input_bind = test, tmp, list(objects), input_bind
        self.live, self.smoothing = live, smoothing
        self.input = "tcp://127.0.0.1:%d" % loopback.free_port()
        self.output = "tcp://127.0.0.1:%d" % loopback.free_port()
        self.process = None
        self.reader = None
        self.log = []
        self.context = zmq.Context.instance()
        self.sub = None

    def start(self):
        config = os.path.join(self.tmp, "refine-%d.yaml" % loopback.free_port())
        if self.live:
            with open(loopback.live_config(self.tmp, self.input, self.output)) as live:
                text = live.read()
            for old, new in (("  bind: false\n", "  bind: %s\n"
                              % ("true" if self.input_bind else "false")),
                             ("stats_interval_s: 1.0", "stats_interval_s: %g"
                              % self.STATS_INTERVAL_S),
                             ("smoothing:\n  enabled: true", "smoothing:\n  enabled: %s"
                              % ("true" if self.smoothing else "false"))):
                assert old in text, old
                text = text.replace(old, new, 1)
            with open(config, "w") as out:
                out.write(text)
        else:
            with open(config, "w") as out:
                out.write("input: {endpoint: '%s', bind: %s}\n"
                          % (self.input, "true" if self.input_bind else "false"))
                out.write("output: {endpoint: '%s', bind: true}\n" % self.output)
                out.write("stats_interval_s: %g\nmodel: {streaming: '%s'}\n"
                          % (self.STATS_INTERVAL_S, loopback.WEIGHTS))
                out.write("fitter: {time_budget_ms: 60000.0}\n")  # no CPU-time guard hit on a loaded host
                out.write("service: {queue: all}\n")  # every frame answered, however busy the host
                if not self.smoothing:
                    out.write("smoothing: {enabled: false}\n")
        command = [loopback.TOCH, "refine", "--config", config, "--idle-exit-s", "60"]
        command += ["--object=" + o for o in self.objects]
        self.process = subprocess.Popen(command, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True)
        self.test.addCleanup(self.stop)
        lines = []
        while not any("toch refine: frames from" in line for line in lines):
            line = self.process.stdout.readline()
            self.test.assertTrue(line, "toch refine exited before it was ready: %s" % lines)
            lines.append(line)
        self.log = lines
        # Its log is drained as it comes, so that a full pipe never blocks it.
        self.reader = threading.Thread(target=lambda: self.log.extend(self.process.stdout),
                                       daemon=True)
        self.reader.start()
        self.sub = self.context.socket(zmq.SUB)
        self.sub.setsockopt(zmq.LINGER, 0)
        for topic in (b"refined", b"stats"):
            self.sub.setsockopt(zmq.SUBSCRIBE, topic)
        self.sub.connect(self.output)
        deadline = time.monotonic() + self.READY_TIMEOUT_S
        while time.monotonic() < deadline:
            if self.sub.poll(100) and self.sub.recv_multipart()[0] == b"stats":
                return self
        self.test.fail("no stats message from toch refine")

    def refined(self, count):
        """The first `count` refined messages (decoded); fails when fewer arrive in time."""
        out = []
        deadline = time.monotonic() + self.REPLY_TIMEOUT_S
        while len(out) < count and time.monotonic() < deadline:
            if self.sub.poll(100):
                topic, payload = self.sub.recv_multipart()
                if topic == b"refined":
                    out.append(msgpack.unpackb(payload, raw=False))
        self.test.assertEqual(len(out), count, "refined messages within %d s; toch refine's "
                              "log:\n%s" % (self.REPLY_TIMEOUT_S, "".join(self.log)))
        return out

    def stop(self):
        if self.sub is not None:
            self.sub.close()
        if self.process.poll() is None:
            self.process.terminate()
            self.process.wait(timeout=30)
        if self.reader is not None:
            self.reader.join(timeout=30)
        self.process.stdout.close()
