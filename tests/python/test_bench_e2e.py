"""`toch bench --mode e2e --quick`: toch refine and a separate toch replay over loopback, the
report's JSON shape, its table and its picture."""

import json
import os
import subprocess
import tempfile
import unittest

import helpers

TOCH = os.environ.get("TOCH_BIN", os.path.join(helpers.REPO, "build", "apps", "toch"))


class BenchE2eTest(unittest.TestCase):
    def test_a_quick_run_reports_every_figure_in_its_documented_shape(self):
        with tempfile.TemporaryDirectory() as out:
            run = subprocess.run([TOCH, "bench", "--mode", "e2e", "--quick", "--out", out],
                                 cwd=helpers.REPO, capture_output=True, text=True, timeout=600)
            self.assertEqual(run.returncode, 0, run.stdout + run.stderr)
            with open(os.path.join(out, "e2e.json")) as stream:
                report = json.load(stream)
            for stage in ("field", "network", "fit", "queue", "total"):
                self.assertGreater(report["stages"][stage]["p50_ms"], 0.0, stage)
                self.assertGreaterEqual(report["stages"][stage]["p99_ms"],
                                        report["stages"][stage]["p50_ms"], stage)
            e2e = report["e2e"]["30"]
            for key in ("p50_ms", "p99_ms", "p999_ms", "drops"):
                self.assertIn(key, e2e)
            self.assertLessEqual(e2e["p50_ms"], e2e["p99_ms"])
            self.assertGreater(e2e["answered"], 0.9 * e2e["sent"])
            # The service's own total never exceeds what the client measured from the send.
            self.assertLessEqual(report["stages"]["total"]["p50_ms"], e2e["p50_ms"])
            self.assertGreater(report["one_euro_e2e_p50_ms"], 0.0)
            self.assertGreater(report["offline_ms_per_frame"], 0.0)
            self.assertIsInstance(report["max_fps"], (int, float))
            self.assertEqual(len(report["max_fps_ladder"]), 1)
            self.assertTrue(report["machine"])
            self.assertEqual({r["method"] for r in report["runs"]}, {"refiner", "one_euro"})
            # Every answer is counted by its status; the refiner's are its own three.
            for r in report["runs"]:
                self.assertEqual(sum(r["statuses"].values()), r["answered"], r)
            self.assertLessEqual({s.split(" ")[0] for s in e2e["statuses"]},
                                 {"refined", "passthrough", "degraded"})
            self.assertGreater(e2e["statuses"].get("refined", 0), 0)
            with open(os.path.join(out, "e2e.md")) as stream:
                table = stream.read()
            self.assertIn("| method | rate | streams | queue | p50 ms |", table)
            self.assertIn("| answered / sent | degraded |", table)
            self.assertIn("toch bench --mode e2e", table)
            self.assertGreater(os.path.getsize(os.path.join(out, "e2e_latency.png")), 10_000)


if __name__ == "__main__":
    unittest.main()
