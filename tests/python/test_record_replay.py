"""`toch record` and `toch replay` end to end, as separate processes over loopback ZeroMQ.

A recording from `toch synth` is replayed into `toch refine` while `toch record` captures both
the tracked frames and the refined stream. The captured frames, replayed into a fresh
`toch refine`, give the same refined stream: a live run's capture reproduces it.
"""

import json
import os
import shutil
import subprocess
import tempfile
import unittest

import msgpack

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


if __name__ == "__main__":
    unittest.main()
