"""`toch refine` with CURVE (security.curve): an authorised client is served; a client without
the keys, or with keys that are not authorised, gets nothing."""

import os
import socket
import subprocess
import tempfile
import time
import unittest

import zmq

from service_process import (BOX_FACES, BOX_VERTICES, FRAME_NS, READY_TIMEOUT_S, TOCH, WEIGHTS,
                             TochClient, hand)


def keygen(base):
    subprocess.run([TOCH, "keygen", "--out", base], check=True, capture_output=True, text=True)
    return base + ".key", base + ".key_secret"


class ServiceSecurityTest(unittest.TestCase):
    def setUp(self):
        tmp = tempfile.TemporaryDirectory()
        self.addCleanup(tmp.cleanup)
        authorised = os.path.join(tmp.name, "authorised")
        os.mkdir(authorised)
        self.service_public, service_secret = keygen(os.path.join(tmp.name, "service"))
        self.client_public, self.client_secret = keygen(os.path.join(authorised, "tracker"))
        _, self.stranger_secret = keygen(os.path.join(tmp.name, "stranger"))
        # The service binds both sockets, as a deployment across hosts would.
        self.frames = "tcp://127.0.0.1:%d" % free_port()
        self.refined = "tcp://127.0.0.1:%d" % free_port()
        config = os.path.join(tmp.name, "live.yaml")
        with open(config, "w") as out:
            out.write("input: {endpoint: '%s', bind: true}\n" % self.frames)
            out.write("output: {endpoint: '%s', bind: true}\n" % self.refined)
            out.write("stats_interval_s: 0.2\nmodel: {streaming: '%s'}\n" % WEIGHTS)
            out.write("fitter: {time_budget_ms: 60000.0}\nservice: {queue: all}\n")
            out.write("security: {curve: {enabled: true, secret_key_file: '%s', "
                      "authorized_keys_dir: '%s'}}\n" % (service_secret, authorised))
        self.service = subprocess.Popen([TOCH, "refine", "--config", config], text=True,
                                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        self.addCleanup(self.stop)

    def stop(self):
        if self.service.poll() is None:
            self.service.terminate()
        self.service.communicate(timeout=30)

    def client(self, secret=None):
        keys = {} if secret is None else {"curve_server_key": self.service_public,
                                           "curve_secret_key": secret}
        c = TochClient(self.frames, self.refined, bind_frames=False, bind_refined=False,
                       context=zmq.Context(), **keys)
        self.addCleanup(c.close)
        return c

    def test_only_an_authorised_client_is_served(self):
        tracker = self.client(self.client_secret)
        stranger = self.client(self.stranger_secret)
        plain = self.client()
        tracker.wait_ready(READY_TIMEOUT_S)
        tracker.register_object("box", BOX_VERTICES, BOX_FACES)
        time.sleep(0.3)
        for t in range(5):
            tracker.send_frame("cam0/right", t, t * FRAME_NS, hand(t), "box")
            # Frames from clients the service does not let in never arrive.
            stranger.send_frame("stranger", t, t * FRAME_NS, hand(t), "box")
            plain.send_frame("plain", t, t * FRAME_NS, hand(t), "box")
        answered = []
        deadline = time.monotonic() + 20
        while len(answered) < 5 and time.monotonic() < deadline:
            reply = tracker.receive(timeout_ms=100)
            if reply and reply[0] == "refined":
                answered.append((reply[1]["stream"], reply[1]["seq"]))
        self.assertEqual(answered, [("cam0/right", t) for t in range(5)])
        # Neither of the others received anything: no ready, no stats, no refined frame.
        for other in (stranger, plain):
            self.assertIsNone(other.receive(timeout_ms=1000))
        self.assertIsNone(self.service.poll())


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


if __name__ == "__main__":
    unittest.main()
