"""`toch record` and `toch replay` end to end, as separate processes over loopback ZeroMQ.

A recording from `toch synth` is replayed into `toch refine` while `toch record` captures both
the tracked frames and the refined stream. The captured frames, replayed into a fresh
`toch refine`, give the same refined stream: a live run's capture reproduces it.
"""

import json
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
import unittest

import msgpack

import helpers

TOCH = os.environ.get("TOCH_BIN", os.path.join(helpers.REPO, "build", "apps", "toch"))
LIVE = os.path.join(helpers.REPO, "configs", "live.yaml")
SYNTH_TINY = os.path.join(helpers.REPO, "configs", "synth_tiny.yaml")
WEIGHTS = os.path.join(helpers.REPO, "models", "streaming", "weights.pt")
TIMEOUT_S = 180
JOIN_WAIT_MS = 1000     # once toch refine serves, the replayer waits this long for it and the
                        # recorders to join
IDLE_EXIT_S = 5


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def read_capture(path):
    """The messages of a .tochcap file (docs/RECORDING.md), parsed independently of the C++."""
    with open(path, "rb") as stream:
        data = stream.read()
    assert data[:8] == b"TOCHCAP\n", data[:8]
    offset, out = 8, []
    while offset < len(data):
        length = int.from_bytes(data[offset:offset + 4], "little")
        kind = data[offset + 4:offset + 5]
        payload = data[offset + 9:offset + 9 + length]
        assert len(payload) == length, "cut record at %d" % offset
        offset += 9 + length
        if kind == b"M":
            out.append(msgpack.unpackb(payload, raw=False))
    return out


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

    def config(self, frames, refined):
        """configs/live.yaml on these endpoints, with a fit budget that never binds, so that the
        refined stream depends only on its input."""
        with open(LIVE) as stream:
            text = stream.read()
        for old, new in (("endpoint: tcp://127.0.0.1:5555", "endpoint: " + frames),
                         ("endpoint: tcp://127.0.0.1:5556", "endpoint: " + refined),
                         ("streaming: models/streaming/weights.pt", "streaming: " + WEIGHTS),
                         ("time_budget_ms: 20.0", "time_budget_ms: 60000.0")):
            self.assertIn(old, text)
            text = text.replace(old, new, 1)
        path = os.path.join(self.tmp, "live-%d.yaml" % free_port())
        with open(path, "w") as out:
            out.write(text)
        return path

    def wait_until_serving(self, refine, endpoint):
        """Waits until `refine` listens on its output `endpoint`: it binds it once its objects are
        loaded and its input is connected, so a loaded host that starts it slowly loses no frame."""
        port = int(endpoint.rsplit(":", 1)[1])
        deadline = time.monotonic() + TIMEOUT_S
        while time.monotonic() < deadline:
            self.assertIsNone(refine.poll(), "toch refine exited before it served")
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                return
            except OSError:
                time.sleep(0.05)
        self.fail("toch refine did not serve on %s within %d s" % (endpoint, TIMEOUT_S))

    def run_through_refine(self, source, name):
        """Replays `source` into a fresh `toch refine`; returns the captured frames and refined
        messages."""
        frames_ep = "tcp://127.0.0.1:%d" % free_port()
        refined_ep = "tcp://127.0.0.1:%d" % free_port()
        refine = subprocess.Popen(
            [TOCH, "refine", "--config", self.config(frames_ep, refined_ep),
             "--idle-exit-s", str(IDLE_EXIT_S)] + ["--object=" + o for o in self.objects],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        captures = {"frames": os.path.join(self.tmp, name + "-frames.tochcap"),
                    "refined": os.path.join(self.tmp, name + "-refined.tochcap")}
        recorders = [
            subprocess.Popen([TOCH, "record", "--sub", frames_ep, "--out", captures["frames"],
                              "--topics", "frame"], stdout=subprocess.PIPE, text=True),
            subprocess.Popen([TOCH, "record", "--sub", refined_ep, "--out", captures["refined"],
                              "--topics", "refined"], stdout=subprocess.PIPE, text=True)]
        try:
            self.wait_until_serving(refine, refined_ep)
            replay = subprocess.run(
                [TOCH, "replay", source, "--pub", frames_ep, "--speed", "2",
                 "--wait-ms", str(JOIN_WAIT_MS)], capture_output=True, text=True,
                timeout=TIMEOUT_S)
            self.assertEqual(replay.returncode, 0, replay.stderr)
            self.assertRegex(replay.stdout, r"replay: sent \d+ messages; send time after due")
            log, _ = refine.communicate(timeout=TIMEOUT_S)
            self.assertEqual(refine.returncode, 0, log)
        finally:
            for recorder in recorders:
                recorder.send_signal(signal.SIGTERM)
            for recorder in recorders:
                out, _ = recorder.communicate(timeout=TIMEOUT_S)
                self.assertEqual(recorder.returncode, 0, out)
                self.assertIn("record: ", out)
            if refine.poll() is None:
                refine.kill()
        return read_capture(captures["frames"]), read_capture(captures["refined"])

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


if __name__ == "__main__":
    unittest.main()
