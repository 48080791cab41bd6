"""The errors a user can cause name the cause and the fix, through the built binary (TOCH_BIN):
a bad config key, a missing model file, a port in use, a child of `toch demo` that fails.

Each case runs the real command and checks its exit status and its message.
"""

import os
import shutil
import subprocess
import tempfile
import unittest

import zmq

import helpers

TOCH = os.environ.get("TOCH_BIN", os.path.join(helpers.REPO, "build", "apps", "toch"))
LIVE = os.path.join(helpers.REPO, "configs", "live.yaml")
TIMEOUT_S = 120


class UserErrorTest(unittest.TestCase):
    def setUp(self):
        if not os.path.exists(TOCH):
            self.fail("the toch binary is not built at %s (set TOCH_BIN)" % TOCH)
        self.tmp = tempfile.mkdtemp(prefix="toch-errors-")
        self.addCleanup(shutil.rmtree, self.tmp, True)

    def config(self, replace, by, source=LIVE):
        """`source` with the first `replace` replaced by `by`, in the temporary folder."""
        with open(source) as stream:
            text = stream.read()
        self.assertIn(replace, text)
        path = os.path.join(self.tmp, os.path.basename(source))
        with open(path, "w") as out:
            out.write(text.replace(replace, by, 1))
        return path

    def failing(self, *args, cwd=helpers.REPO):
        result = subprocess.run([TOCH] + [str(a) for a in args], capture_output=True, text=True,
                                cwd=cwd, timeout=TIMEOUT_S)
        self.assertNotEqual(result.returncode, 0, result.stdout)
        self.assertNotIn("terminate called", result.stderr)
        return result.stderr

    def test_a_misspelt_key_is_named_with_its_line_and_the_likely_key(self):
        path = self.config("  contact_threshold: 0.3", "  contact_treshold: 0.3")
        with open(path) as stream:
            line = 1 + stream.read().split("contact_treshold")[0].count("\n")
        error = self.failing("bench", "--config", path, "--quick")
        self.assertIn("%s:%d: key 'fitter.contact_treshold' is not a known key" % (path, line),
                      error)
        self.assertIn("is not a known key (did you mean 'contact_threshold'?). The keys here are",
                      error)
        self.assertIn("correspondence_weight", error)  # the keys that are known there

    def test_an_unknown_key_lists_the_known_ones_without_a_guess(self):
        path = self.config("fitter:", "colour: blue\nfitter:")
        error = self.failing("bench", "--config", path, "--quick")
        self.assertIn("key 'colour' is not a known key", error)
        self.assertNotIn("did you mean", error)
        self.assertIn("fitter", error)

    def test_the_keypoint_fit_the_adaptive_smoothing_and_the_fusion_are_configured_and_checked(self):
        for replace, by, named in (
                ("  keypoint_sigma_m: 0.005", "  keypoint_sigma_m: -0.005", "keypoint_sigma_m"),
                ("    articulation_rad: 0.05", "    articulation_rad: 0.0",
                 "adaptation.articulation_rad"),
                ("    window_frames: 30", "    window_frame: 30", "smoothing.adaptive.window_frame"),
                ("  network_sigma_m: 0.004", "  network_sigma_m: 0.0", "network_sigma_m"),
                ("  finger_lever_m: 0.0", "  finger_levers_m: 0.0", "fusion.finger_levers_m"),
                ("  floor_m: 0.020", "  floor_m: 0.0", "CorrectionBoundOptions::floor_m"),
                ("  noise_multiple: 3.0", "  noise_multiples: 3.0", "bound.noise_multiples")):
            path = self.config(replace, by)
            error = self.failing("refine", "--config", path, "--max-frames", 1)
            self.assertIn(named, error)

    def test_an_offline_first_pass_that_names_no_file_says_how_to_fix_it(self):
        offline = os.path.join(helpers.REPO, "configs", "offline.yaml")
        path = self.config("  config: configs/live.yaml", "  config: configs/nowhere.yaml", offline)
        error = self.failing("refine-offline", path, "--out", os.path.join(self.tmp, "out.tochrec"),
                             "--config", path)
        self.assertIn("first_pass.config", error)
        self.assertIn("names 'configs/nowhere.yaml', which does not exist", error)
        self.assertIn('"" turns the first pass off', error)

    def test_a_transfer_does_not_read_the_first_pass_it_does_not_run(self):
        offline = os.path.join(helpers.REPO, "configs", "offline.yaml")
        path = self.config("  config: configs/live.yaml", "  config: configs/nowhere.yaml", offline)
        source = os.path.join(self.tmp, "not_a_recording.tochrec")
        with open(source, "w") as out:
            out.write("not a recording")
        error = self.failing("transfer", "--source", source, "--target-object", source,
                             "--out", os.path.join(self.tmp, "out.tochrec"), "--config", path)
        self.assertNotIn("first_pass", error)
        self.assertIn("not_a_recording.tochrec", error)

    def test_missing_weights_say_where_they_were_looked_for(self):
        for command in (["bench", "--quick"], ["refine", "--max-frames", 1]):
            path = self.config("streaming: models/streaming/weights.pt",
                               "streaming: models/nowhere/weights.pt")
            error = self.failing(*command, "--config", path, cwd=self.tmp)
            self.assertIn("models/nowhere/weights.pt' do not exist (key model.streaming)", error)
            self.assertIn("run from the repository root", error)
            self.assertIn(os.path.realpath(self.tmp), error)

    def test_a_port_in_use_is_named_with_the_fix(self):
        context = zmq.Context.instance()
        holder = context.socket(zmq.PUB)
        holder.setsockopt(zmq.LINGER, 0)
        port = holder.bind_to_random_port("tcp://127.0.0.1")
        self.addCleanup(holder.close)
        error = self.failing("refine", "--config", LIVE, "--output",
                             "tcp://127.0.0.1:%d" % port, "--max-frames", 1)
        self.assertIn("cannot bind 'tcp://127.0.0.1:%d'" % port, error)
        self.assertIn("Address already in use", error)
        self.assertIn("choose another port", error)

    def test_a_demo_child_that_fails_is_named_with_its_log(self):
        path = self.config("stats_interval_s: 1.0", "stats_interval_s: 1.0\ncolour: blue", LIVE)
        out = os.path.join(self.tmp, "demo")
        error = self.failing("demo", "--out", out, "--frames", 2, "--config", path)
        log = os.path.join(out, "wire", "refine.log")
        self.assertIn("toch refine exited with status 1; the end of its log (%s)" % log, error)
        self.assertIn("key 'colour' is not a known key", error)  # the child's own message
        self.assertFalse(os.path.exists(os.path.join(out, "summary.json")))
        # The recorders it started were killed and reaped with it: none is left on its captures.
        listing = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
        self.assertNotIn(os.path.join(out, "wire"), listing)

    def test_weights_on_the_command_line_are_named_when_missing(self):
        error = self.failing("refine", "--config", LIVE, "--weights", "nowhere/weights.pt",
                             "--max-frames", 1)
        self.assertIn("--weights: ", error)
        self.assertIn("nowhere/weights.pt' do not exist", error)


if __name__ == "__main__":
    unittest.main()
