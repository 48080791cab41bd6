"""`toch refine` as a subprocess on loopback, with a TochClient as its tracker and consumer.

The client binds both endpoints (its frames on an XPUB socket, the answers on a SUB socket) and
the service connects to them, so that the service can be stopped and started again on the same
endpoints while the client stays.
"""

import collections
import os
import subprocess
import sys
import time

import helpers

sys.path.insert(0, os.path.join(helpers.REPO, "clients"))
from toch_client import TochClient  # noqa: E402

TOCH = os.environ.get("TOCH_BIN", os.path.join(helpers.REPO, "build", "apps", "toch"))
WEIGHTS = os.path.join(helpers.REPO, "models", "streaming", "weights.pt")
FRAME_NS = 33_333_333
READY_TIMEOUT_S = 60           # the service loads its model first
REPLY_TIMEOUT_S = 10

BOX_VERTICES = [[sx * 0.03, sy * 0.03, sz * 0.03] for sz in (-1, 1) for sy in (-1, 1)
                for sx in (-1, 1)]
BOX_FACES = [[0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5], [0, 1, 5], [0, 5, 4],
             [2, 6, 7], [2, 7, 3], [0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6]]


def hand(t):
    """A right hand hovering over the box, moving 1 mm a frame."""
    pose = [0.0] * 48
    pose[3 * 2 + 2] = 0.3
    return {"side": "right", "pose": pose, "betas": [0.0] * 10,
            "trans": [0.09, 0.045 + 0.001 * (t % 20), 0.0]}


def confirm_object(client, object_id, timeout_s=REPLY_TIMEOUT_S, keep=None):
    """Sends frames of a probe stream that name `object_id` until one comes back with the object
    known (the service prepares an in-band mesh off its receive path, so a frame sent right after
    the mesh may still find it unknown). The other messages received meanwhile go to `keep`."""
    stream = "probe/" + object_id
    deadline = time.monotonic() + timeout_s
    seq = 0
    while time.monotonic() < deadline:
        client.send_frame(stream, seq, seq * FRAME_NS, hand(seq), object_id)
        seq += 1
        answer_by = time.monotonic() + 0.2
        while time.monotonic() < answer_by:
            reply = client.receive(timeout_ms=20)
            if reply is None:
                continue
            if reply[0] == "refined" and reply[1]["stream"] == stream:
                if reply[1].get("reason") != "unknown_object":
                    return
            elif keep is not None:
                keep(reply)
    raise AssertionError("object '%s' was never registered" % object_id)


def rss_kib(pid):
    with open("/proc/%d/status" % pid) as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS for %d" % pid)


class ServiceProcess:
    """One client and the `toch refine` serving it; `extra_config` is YAML appended to the
    config (a `service:` block, say)."""

    def __init__(self, tmp, extra_config=""):
        self.client = TochClient("tcp://127.0.0.1:*", "tcp://127.0.0.1:*", bind_frames=True,
                                 bind_refined=True)
        self.config = os.path.join(tmp, "live.yaml")
        with open(self.config, "w") as out:
            out.write("input: {endpoint: '%s', bind: false}\n" % self.client.frames_endpoint)
            out.write("output: {endpoint: '%s', bind: false}\n" % self.client.refined_endpoint)
            out.write("stats_interval_s: 0.2\nmodel: {streaming: '%s'}\n" % WEIGHTS)
            # A CPU-time guard that never binds: a loaded host must not turn a frame degraded (the
            # fit's work budget does not depend on the load).
            out.write("fitter: {time_budget_ms: 60000.0}\n")
            out.write(extra_config)
        self.process = None
        self.stats = []
        self.refined = []
        self.ready = None

    def start(self):
        """Starts the service and waits until it is ready; returns its `ready` message."""
        while self.client.receive(timeout_ms=0) is not None:
            pass  # what an earlier run of the service left queued (its last ready, say)
        self.process = subprocess.Popen([TOCH, "refine", "--config", self.config],
                                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                        text=True)
        self.client.forget_subscriptions()
        self.ready = self.client.wait_ready(READY_TIMEOUT_S)
        return self.ready

    def stop(self):
        """SIGTERM; returns the exit code and the log."""
        if self.process.poll() is None:
            self.process.terminate()
        log, _ = self.process.communicate(timeout=30)
        return self.process.returncode, log

    def close(self):
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.communicate()
        self.client.close()

    def register_box(self):
        self.client.register_object("box", BOX_VERTICES, BOX_FACES)
        confirm_object(self.client, "box", keep=self._keep)

    def _keep(self, reply):
        topic, message = reply
        if topic == "stats":
            self.stats.append(message)
        elif topic == "refined":
            self.refined.append(message)
        else:
            self.ready = message

    def send(self, stream, seq, t=None, obj="box"):
        t = seq if t is None else t
        self.client.send_frame(stream, seq, t * FRAME_NS, hand(t), obj, (1, 0, 0, 0), (0, 0, 0))

    def pump(self, until, timeout_s=REPLY_TIMEOUT_S):
        """Receives until `until()` holds; False when the time ran out."""
        deadline = time.monotonic() + timeout_s
        while not until():
            if time.monotonic() > deadline:
                return False
            reply = self.client.receive(timeout_ms=50)
            if reply is not None:
                self._keep(reply)
        return True

    def answered(self, stream):
        return [m["seq"] for m in self.refined if m["stream"] == stream]

    def counted(self, key):
        """The sum of `stats[key]` over every stats message so far."""
        total = collections.Counter()
        for s in self.stats:
            total.update(s.get(key, {}))
        return total

    def wait_counted(self, key, reason, count, timeout_s=REPLY_TIMEOUT_S):
        return self.pump(lambda: self.counted(key)[reason] >= count, timeout_s)
