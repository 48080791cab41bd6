"""A user's own hand model end to end: `--hand` on the commands that pose a hand.

The model is MANO-like and built by the tests (mano_like_hand.py: another topology, shape and
wrist origin, with pose correctives), never MANO's own data. A dataset synthesised with it drives
`toch refine` (over loopback), `toch refine-offline` and `toch eval` with the shipped weights,
which were trained on the embedded hand and serve this one through the template map; weights
trained on it with `toch train --hand` belong to it and are refused for another hand.
"""

import json
import os
import shutil
import subprocess
import tempfile
import unittest

import msgpack
import numpy as np

import helpers
import loopback
import mano_like_hand
import tochhand
from loopback import TIMEOUT_S, TOCH, read_recording

SYNTH_TINY = os.path.join(helpers.REPO, "configs", "synth_tiny.yaml")
TRAIN = os.path.join(helpers.REPO, "configs", "train.yaml")
OFFLINE = os.path.join(helpers.REPO, "configs", "offline.yaml")
OFFLINE_WEIGHTS = os.path.join(helpers.REPO, "models", "offline", "weights.pt")


def keypoints(model, hand):
    """The 21 keypoints of a wire hand (`pose`, `betas`, `trans`, `side`) posed with `model`; a
    left hand is the mirrored right hand."""
    pose = np.asarray(hand["pose"], np.float64).reshape(16, 3)
    trans = np.asarray(hand["trans"], np.float64)
    left = hand.get("side", "right") == "left"
    if left:
        pose = pose * np.array([1.0, -1.0, -1.0])
        trans = trans * np.array([-1.0, 1.0, 1.0])
    _, points = tochhand.pose(model, pose.reshape(-1), hand["betas"], trans)
    return points * np.array([-1.0, 1.0, 1.0]) if left else points


def mpjpe_mm(model, hands, truth):
    return 1e3 * float(np.mean([np.linalg.norm(keypoints(model, a) - keypoints(model, b),
                                               axis=1).mean() for a, b in zip(hands, truth)]))


class HandModelTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="toch-hand-")
        cls.hand = mano_like_hand.write(os.path.join(cls.tmp, "mano_like.tochhand"))
        cls.model = tochhand.read(cls.hand)
        cls.data = os.path.join(cls.tmp, "data")
        subprocess.run([TOCH, "synth", "--config", SYNTH_TINY, "--out", cls.data,
                        "--hand", cls.hand], check=True, capture_output=True, timeout=TIMEOUT_S)
        with open(os.path.join(cls.data, "manifest.json")) as stream:
            manifest = json.load(stream)
        cls.objects = ["%s=%s" % (o["id"], os.path.join(cls.data, o["mesh"]))
                       for o in manifest["objects"] if o["split"] == "test"]
        test_dir = os.path.join(cls.data, "test", "B")
        cls.recordings = [os.path.join(test_dir, name) for name in sorted(os.listdir(test_dir))]

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def toch(self, *args, ok=True):
        result = subprocess.run([TOCH] + list(args), capture_output=True, text=True,
                                timeout=TIMEOUT_S, cwd=helpers.REPO)
        if ok:
            self.assertEqual(result.returncode, 0, result.stdout + result.stderr)
        return result

    def test_synth_plans_its_grasps_with_the_given_hand(self):
        # The same seed with the embedded hand plans other grasps: the planner closed this hand's
        # own fingers onto the objects.
        default_data = os.path.join(self.tmp, "default")
        subprocess.run([TOCH, "synth", "--config", SYNTH_TINY, "--out", default_data],
                       check=True, capture_output=True, timeout=TIMEOUT_S)
        name = os.path.basename(self.recordings[0])
        _, clean, _ = read_recording(self.recordings[0])
        _, default_clean, _ = read_recording(os.path.join(default_data, "test", "B", name))
        self.assertNotEqual([f["hand"] for f in clean], [f["hand"] for f in default_clean])

    def test_refine_serves_the_hand_with_the_shipped_weights(self):
        header, clean, noisy = read_recording(self.recordings[0])
        frames, refined = loopback.run_through_refine(
            self, self.tmp, self.recordings[0], "mano", self.objects, ["--hand", self.hand])
        self.assertEqual(len(refined), len(noisy))
        answers = sorted((msgpack.unpackb(m["payload"]) for m in refined), key=lambda r: r["seq"])
        self.assertIn("refined", {a["status"] for a in answers})
        truth = [f["hand"] for f in clean]
        raw = mpjpe_mm(self.model, [f["hand"] for f in noisy], truth)
        out = mpjpe_mm(self.model, [a["hand"] for a in answers], truth)
        self.assertLess(out, raw + 2.0, "refined %.2f mm against raw %.2f mm" % (out, raw))

    def test_refine_offline_serves_the_hand(self):
        out_path = os.path.join(self.data, "test", "B", "offline_refined.tochrec")
        self.toch("refine-offline", self.recordings[0], "--out", out_path, "--hand", self.hand)
        _, clean, noisy = read_recording(self.recordings[0])
        _, _, refined = read_recording(out_path)
        truth = [f["hand"] for f in clean]
        raw = mpjpe_mm(self.model, [f["hand"] for f in noisy], truth)
        out = mpjpe_mm(self.model, [f["hand"] for f in refined], truth)
        self.assertLess(out, raw + 2.0, "refined %.2f mm against raw %.2f mm" % (out, raw))

    def test_eval_scores_the_hand_it_is_given(self):
        # The same recordings scored with the embedded hand instead would pose other hands: the
        # raw MPJPE is the same (both streams use one model), the methods' hands are this model's.
        out = os.path.join(self.tmp, "eval.json")
        self.toch("eval", "--data", self.data, "--sets", "B", "--max-sequences", "1",
                  "--json", out, "--hand", self.hand)
        with open(out) as stream:
            scores = json.load(stream)["sets"]["B"]
        _, clean, noisy = read_recording(self.recordings[0])
        raw = mpjpe_mm(self.model, [f["hand"] for f in noisy], [f["hand"] for f in clean])
        self.assertAlmostEqual(scores["raw"]["mpjpe_mm"], raw, delta=0.05)
        for method in ("stream", "fit_only", "offline"):
            self.assertLess(scores[method]["mpjpe_mm"], raw + 2.0, method)

    def test_weights_belong_to_the_hand_they_were_trained_on(self):
        config = os.path.join(self.tmp, "train.yaml")
        with open(TRAIN) as stream:
            text = stream.read()
        for old, new in (("data_dir: data/synth", "data_dir: " + self.data),
                         ("out_dir: models/streaming", "out_dir: " + os.path.join(self.tmp, "w")),
                         ("steps: 2400", "steps: 2"),
                         ("noise_sets: [B, T0.02, R-low, R-high]", "noise_sets: [B]"),
                         ("eval_noise_sets: [B, T0.01, R-low, R-high]", "eval_noise_sets: [B]")):
            self.assertIn(old, text)
            text = text.replace(old, new, 1)
        with open(config, "w") as out:
            out.write(text)
        self.toch("train", "--config", config, "--hand", self.hand)
        weights = os.path.join(self.tmp, "w", "weights.pt")
        with open(os.path.join(self.tmp, "w", "model_card.md")) as stream:
            self.assertIn("fnv1a64:", stream.read())
        # Another hand (the embedded one) is refused, with the fix.
        refused = self.toch("refine", "--weights", weights, "--max-frames", "1", ok=False)
        self.assertNotEqual(refused.returncode, 0)
        self.assertIn("trained on the hand model", refused.stderr)
        self.assertIn("--hand", refused.stderr)
        # Its own hand is served by them, with no template map.
        _, refined = loopback.run_through_refine(
            self, self.tmp, self.recordings[0], "own", self.objects, ["--hand", self.hand],
            weights=weights)
        self.assertTrue(refined)

    def test_a_file_that_is_not_a_hand_model_names_the_flag(self):
        bad = os.path.join(self.tmp, "bad.tochhand")
        with open(bad, "wb") as out:
            out.write(b"not a hand")
        result = self.toch("refine-offline", self.recordings[0], "--out",
                           os.path.join(self.tmp, "x.tochrec"), "--hand", bad, ok=False)
        self.assertNotEqual(result.returncode, 0)
        self.assertIn("--hand", result.stderr)
        self.assertIn("bad magic", result.stderr)


if __name__ == "__main__":
    unittest.main()
