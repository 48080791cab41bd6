"""The `toch` command line on small inputs, through the built binary (TOCH_BIN).

Also cross-checks the C++ posing (`toch hand export --params`) against the reference equations in
scripts/tochhand.py, on the embedded default hand and on a synthetic MANO import.
"""

import json
import os
import re
import subprocess
import tempfile
import unittest

import numpy as np
import zmq
import zmq.auth

import helpers
import tochhand
from mano_like import pickled, synthetic_mano

TOCH = os.environ.get("TOCH_BIN", os.path.join(helpers.REPO, "build", "apps", "toch"))
DEFAULT_MODEL = os.path.join(helpers.REPO, "data", "hand", "webxr_right.tochhand")
POSE_TOLERANCE_M = 2e-6   # the C++ side stores posed vertices as float32
NUM_POSE_TRIALS = 5
SEED = 3


def read_obj(path):
    vertices, faces = [], []
    with open(path) as stream:
        for line in stream:
            parts = line.split()
            if parts and parts[0] == "v":
                vertices.append([float(x) for x in parts[1:4]])
            elif parts and parts[0] == "f":
                faces.append([int(x.split("/")[0]) - 1 for x in parts[1:4]])
    return np.array(vertices), np.array(faces)


def write_box_obj(path, half, centre):
    corners = np.array([[(i & 1) * 2 - 1, ((i >> 1) & 1) * 2 - 1, ((i >> 2) & 1) * 2 - 1]
                        for i in range(8)], dtype=np.float64) * half + centre
    quads = [[0, 4, 6, 2], [1, 3, 7, 5], [0, 1, 5, 4], [2, 6, 7, 3], [0, 2, 3, 1], [4, 5, 7, 6]]
    with open(path, "w") as out:
        for c in corners:
            out.write("v %.9g %.9g %.9g\n" % tuple(c))
        for a, b, c, d in quads:
            out.write("f %d %d %d\nf %d %d %d\n" % (a + 1, b + 1, c + 1, a + 1, c + 1, d + 1))


class CliTest(unittest.TestCase):
    def setUp(self):
        if not os.path.exists(TOCH):
            self.fail("the toch binary is not built at %s (set TOCH_BIN)" % TOCH)
        self.tmp = tempfile.TemporaryDirectory()
        self.addCleanup(self.tmp.cleanup)

    def path(self, name):
        return os.path.join(self.tmp.name, name)

    def toch(self, *args, ok=True):
        result = subprocess.run([TOCH] + [str(a) for a in args], capture_output=True, text=True)
        if ok:
            self.assertEqual(result.returncode, 0, result.stderr)
        else:
            self.assertNotEqual(result.returncode, 0, result.stdout)
        return result

    def test_every_command_has_help(self):
        for command in [[], ["bench"], ["demo"], ["field"], ["hand"], ["hand", "export"],
                        ["hand", "import-mano"], ["keygen"], ["metrics"]]:
            out = self.toch(*command, "--help").stdout
            self.assertIn("Usage", out)

    def test_keygen_writes_a_pair_that_zeromq_reads_and_never_overwrites_it(self):
        out = self.toch("keygen", "--out", self.path("server")).stdout
        public, none = zmq.auth.load_certificate(self.path("server.key"))
        self.assertIsNone(none)
        public_too, secret = zmq.auth.load_certificate(self.path("server.key_secret"))
        self.assertEqual(public, public_too)
        self.assertEqual(zmq.curve_public(secret), public)
        self.assertIn(public.decode(), out)
        self.assertEqual(os.stat(self.path("server.key_secret")).st_mode & 0o777, 0o600)
        again = self.toch("keygen", "--out", self.path("server"), ok=False)
        self.assertIn("exists already", again.stderr)
        self.assertEqual(zmq.auth.load_certificate(self.path("server.key_secret"))[1], secret)

    def test_demo_refines_its_grasp_and_accounts_for_every_frame(self):
        weights = os.path.join(helpers.REPO, "models", "streaming", "weights.pt")
        config = os.path.join(helpers.REPO, "configs", "live.yaml")
        out = self.toch("demo", "--out", self.path("demo"), "--frames", 2,
                        "--weights", weights, "--config", config).stdout
        statuses = {}
        for count, status in re.findall(r"^refine: (\d+) frames? (refined|passthrough|degraded)",
                                        out, re.M):
            statuses[status] = statuses.get(status, 0) + int(count)
        # Every tracked frame of the synthesised grasp is answered over the wire: the two warm-up
        # frames pass through, the rest are refined unless a fit ran out of its budget on a loaded
        # host (degraded).
        sent = re.search(r"^refine: (\d+) frames sent by toch replay, (\d+) refined messages "
                         r"received", out, re.M)
        self.assertIsNotNone(sent, out)
        frames = int(sent.group(1))
        self.assertGreater(frames, 30, out)
        self.assertEqual(int(sent.group(2)), frames, out)
        self.assertEqual(sum(statuses.values()), frames, out)
        self.assertEqual(statuses.get("passthrough"), 2, out)
        self.assertGreater(statuses.get("refined", 0), 0, out)
        with open(self.path(os.path.join("demo", "summary.json"))) as stream:
            quality = json.load(stream)["quality"]
        # A degraded frame goes out as the tracker's: the refined hand beats the raw one when most
        # frames went out refined (a loaded host degrades many), and is never worse by much.
        raw, refined = quality["raw"]["mpjpe_mm"], quality["refined"]["mpjpe_mm"]
        self.assertLess(refined, raw + 1.0, out)
        if statuses.get("refined", 0) > 50:
            self.assertLess(refined, raw, out)

    def test_bench_stages_quick_reports_every_cell_with_positive_timings(self):
        # From the repository root, where the default config and its weights are found.
        out = self.path("bench")
        result = subprocess.run([TOCH, "bench", "--mode", "stages", "--quick", "--out", out],
                                capture_output=True, text=True, cwd=helpers.REPO, timeout=300)
        self.assertEqual(result.returncode, 0, result.stderr)
        with open(os.path.join(out, "stage_bench.json")) as stream:
            report = json.load(stream)
        stages = ["field", "network", "fit", "total"]
        self.assertEqual(sorted(report["stages"]), sorted(stages))
        for stage in stages:
            self.assertEqual(sorted(report["stages"][stage]), ["p50_ms", "p99_ms"])
        # N of 500 to 4000 at about 100k triangles, then about 1k and 16k triangles at N = 2000.
        cells = [(c["points"], c["target_faces"]) for c in report["grid"]]
        self.assertEqual(cells, [(500, 100000), (1000, 100000), (2000, 100000), (4000, 100000),
                                 (2000, 1000), (2000, 16000)])
        self.assertEqual(report["headline"], {"points": 2000, "target_faces": 100000})
        headline = report["grid"][2]
        for cell in report["grid"]:
            self.assertEqual(cell["frames"], 30)
            for faces in cell["object_faces"]:
                self.assertLess(abs(faces - cell["target_faces"]), 0.05 * cell["target_faces"])
            for stage in stages:
                timing = cell["stages"][stage]
                self.assertGreater(timing["p50_ms"], 0.0, (cell["points"], stage))
                self.assertGreaterEqual(timing["p99_ms"], timing["p50_ms"])
        for stage in stages:
            self.assertEqual(report["stages"][stage]["p50_ms"],
                             headline["stages"][stage]["p50_ms"])
        with open(os.path.join(out, "stage_bench.md")) as stream:
            markdown = stream.read()
        self.assertEqual(markdown.count("| grows with | N | triangles | p50 ms | p99 ms |"), 4)
        self.assertIn(markdown.split("\n\n", 1)[1], result.stdout)

    def test_bench_refuses_a_face_count_out_of_range(self):
        result = subprocess.run([TOCH, "bench", "--quick", "--faces", "10"], capture_output=True,
                                text=True, cwd=helpers.REPO, timeout=60)
        self.assertNotEqual(result.returncode, 0)
        self.assertIn("faces 10 is outside [1000, 1000000]", result.stderr)

    def test_export_without_params_writes_the_canonical_template(self):
        self.toch("hand", "export", "--out", self.path("t.obj"))
        vertices, faces = read_obj(self.path("t.obj"))
        model = tochhand.read(DEFAULT_MODEL)
        np.testing.assert_allclose(vertices, model["v_template"], atol=1e-7)
        np.testing.assert_array_equal(faces, model["faces"])

    def check_posing_matches_reference(self, model_path, extra_args):
        model = tochhand.read(model_path)
        rng = np.random.default_rng(SEED)
        for trial in range(NUM_POSE_TRIALS):
            params = {"pose": (0.4 * rng.standard_normal(48)).tolist(),
                      "betas": rng.standard_normal(10).tolist(),
                      "trans": (0.1 * rng.standard_normal(3)).tolist(), "side": "right"}
            with open(self.path("p.json"), "w") as out:
                json.dump(params, out)
            self.toch("hand", "export", "--params", self.path("p.json"), *extra_args,
                      "--out", self.path("h.obj"))
            vertices, _ = read_obj(self.path("h.obj"))
            want, _ = tochhand.pose(model, params["pose"], params["betas"], params["trans"])
            np.testing.assert_allclose(vertices, want, atol=POSE_TOLERANCE_M,
                                       err_msg="trial %d" % trial)

    def test_cpp_posing_matches_the_reference_equations(self):
        self.check_posing_matches_reference(DEFAULT_MODEL, [])

    def test_import_mano_then_pose_with_pose_correctives(self):
        with open(self.path("MANO_RIGHT.pkl"), "wb") as out:
            out.write(pickled(synthetic_mano()))
        result = self.toch("hand", "import-mano", self.path("MANO_RIGHT.pkl"),
                           "--out", self.path("mano.tochhand"))
        self.assertIn("779 vertices", result.stdout)
        self.assertIn("pose correctives yes", result.stdout)
        self.check_posing_matches_reference(self.path("mano.tochhand"),
                                            ["--model", self.path("mano.tochhand")])

    def test_left_hand_export_is_the_mirrored_right_hand(self):
        params = {"pose": [0.1 * (i % 7) for i in range(48)], "side": "left"}
        with open(self.path("l.json"), "w") as out:
            json.dump(params, out)
        self.toch("hand", "export", "--params", self.path("l.json"), "--out", self.path("l.obj"))
        left, left_faces = read_obj(self.path("l.obj"))
        mirrored = np.array(params["pose"]).reshape(16, 3) * [1, -1, -1]
        want, _ = tochhand.pose(tochhand.read(DEFAULT_MODEL), mirrored.ravel(), np.zeros(10),
                                np.zeros(3))
        np.testing.assert_allclose(left, want * [-1, 1, 1], atol=POSE_TOLERANCE_M)

    def test_bad_params_name_the_key(self):
        with open(self.path("bad.json"), "w") as out:
            json.dump({"pose": [0.0] * 47}, out)
        err = self.toch("hand", "export", "--params", self.path("bad.json"), "--out",
                        self.path("x.obj"), ok=False).stderr
        self.assertIn("\"pose\" must be an array of 48 numbers", err)

    def test_malformed_obj_gets_its_line_number(self):
        self.toch("hand", "export", "--out", self.path("t.obj"))
        with open(self.path("broken.obj"), "w") as out:
            out.write("v 0 0 0\nv 1 0 0\nv 0 1 oops\nf 1 2 3\n")
        err = self.toch("field", "--hand", self.path("t.obj"), "--object", self.path("broken.obj"),
                        "--out", self.path("f.csv"), ok=False).stderr
        self.assertIn("broken.obj:3:", err)

    def test_field_from_samples_and_from_sampling(self):
        self.toch("hand", "export", "--out", self.path("t.obj"))
        # A box under the palm (the palm faces -y), its top 2 cm below the lowest hand vertex.
        top = read_obj(self.path("t.obj"))[0][:, 1].min() - 0.02
        write_box_obj(self.path("box.obj"), np.array([0.06, 0.01, 0.06]),
                      np.array([-0.06, top - 0.01, 0]))
        self.toch("field", "--hand", self.path("t.obj"), "--object", self.path("box.obj"),
                  "--num-points", 300, "--seed", 4, "--out", self.path("f.csv"))
        field = np.genfromtxt(self.path("f.csv"), delimiter=",", names=True)
        self.assertEqual(field.dtype.names,
                         ("x", "y", "z", "nx", "ny", "nz", "c", "d", "yx", "yy", "yz"))
        self.assertEqual(len(field), 300)
        hits = field[field["c"] == 1]
        self.assertGreater(len(hits), 0)
        self.assertGreater(np.sum(hits["ny"] > 0.99), len(hits) // 2)  # mostly the top face
        self.assertTrue(np.all((hits["d"] > 0) & (hits["d"] <= 0.1)))
        # The same points given as samples give the same field.
        with open(self.path("s.csv"), "w") as out:
            out.write("x,y,z,nx,ny,nz\n")
            for row in field:
                out.write("%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n" % tuple(row[k] for k in
                                                                  ("x", "y", "z", "nx", "ny", "nz")))
        self.toch("field", "--hand", self.path("t.obj"), "--object", self.path("box.obj"),
                  "--samples", self.path("s.csv"), "--out", self.path("g.csv"))
        again = np.genfromtxt(self.path("g.csv"), delimiter=",", names=True)
        np.testing.assert_array_equal(again["c"], field["c"])
        np.testing.assert_allclose(again["d"], field["d"], atol=1e-6)

    def test_field_repairs_a_damaged_object_and_refuses_a_sheet(self):
        self.toch("hand", "export", "--out", self.path("t.obj"))
        top = read_obj(self.path("t.obj"))[0][:, 1].min() - 0.02
        write_box_obj(self.path("box.obj"), np.array([0.06, 0.01, 0.06]),
                      np.array([-0.06, top - 0.01, 0]))
        # The same box with every other triangle wound the wrong way: repaired on reading, it
        # gives the intact box's field exactly.
        with open(self.path("box.obj")) as stream, open(self.path("flipped.obj"), "w") as out:
            for i, line in enumerate(l for l in stream):
                parts = line.split()
                if parts[0] == "f" and i % 2:
                    line = "f %s %s %s\n" % (parts[1], parts[3], parts[2])
                out.write(line)
        self.toch("field", "--hand", self.path("t.obj"), "--object", self.path("box.obj"),
                  "--num-points", 300, "--seed", 4, "--out", self.path("f.csv"))
        run = self.toch("field", "--hand", self.path("t.obj"), "--object",
                        self.path("flipped.obj"), "--num-points", 300, "--seed", 4, "--out",
                        self.path("g.csv"))
        self.assertIn("repaired the mesh: reversed", run.stdout + run.stderr)
        intact = np.genfromtxt(self.path("f.csv"), delimiter=",", names=True)
        repaired = np.genfromtxt(self.path("g.csv"), delimiter=",", names=True)
        self.assertGreater(np.sum(intact["c"]), 0)
        np.testing.assert_array_equal(repaired["c"], intact["c"])
        np.testing.assert_array_equal(repaired["ny"], intact["ny"])
        with open(self.path("card.obj"), "w") as out:
            out.write("v 0 0 0\nv 0.1 0 0\nv 0.1 0.1 0\nv 0 0.1 0\nf 1 2 3 4\n")
        err = self.toch("field", "--hand", self.path("t.obj"), "--object", self.path("card.obj"),
                        "--out", self.path("h.csv"), ok=False).stderr
        self.assertIn("card.obj: the mesh encloses no volume", err)
        self.assertIn("watertight", err)

    def test_field_rejects_a_hand_of_another_topology(self):
        write_box_obj(self.path("box.obj"), np.array([0.05, 0.05, 0.05]), np.zeros(3))
        err = self.toch("field", "--hand", self.path("box.obj"), "--object", self.path("box.obj"),
                        "--out", self.path("f.csv"), ok=False).stderr
        self.assertIn("toch hand export", err)

    def test_metrics_of_a_hand_sunk_into_a_box(self):
        self.toch("hand", "export", "--out", self.path("t.obj"))
        # The box's top face 5 mm above the lowest palm vertex: the hand penetrates.
        vertices, _ = read_obj(self.path("t.obj"))
        top = vertices[:, 1].min() + 0.005
        write_box_obj(self.path("box.obj"), np.array([0.15, 0.02, 0.15]),
                      np.array([-0.06, top - 0.02, 0.0]))
        out = json.loads(self.toch("metrics", "--hand", self.path("t.obj"), "--object",
                                   self.path("box.obj"), "--gt-hand", self.path("t.obj"),
                                   "--json").stdout)
        self.assertGreater(out["iv_cm3"], 0.0)
        self.assertAlmostEqual(out["pen_max_mm"], 5.0, delta=0.05)
        self.assertGreater(out["contact_points"], 0)
        self.assertEqual(out["mpvpe_mm"], 0.0)
        self.assertEqual(out["ciou_pct"], 100.0)


if __name__ == "__main__":
    unittest.main()
