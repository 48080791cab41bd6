"""scripts/import_mano.py on synthetic pickles in the object layout of MPI's MANO_RIGHT.pkl and
MANO_LEFT.pkl (chumpy objects, scipy.sparse, protocol 2; never MANO's data)."""

import contextlib
import io
import os
import pickle
import sys
import tempfile
import unittest

import numpy as np

import helpers  # noqa: F401  (puts scripts/ on the path)
import import_mano
import tochhand
from mano_like import PARENTS, Ch, chumpy, mano_arrays, pickled, synthetic_mano, synthetic_mesh

# float32 storage of values of at most a few units.
STORED = dict(rtol=1e-6, atol=1e-7)


class ImportManoTest(unittest.TestCase):
    def setUp(self):
        self.directory = tempfile.TemporaryDirectory()
        self.addCleanup(self.directory.cleanup)

    def write(self, data, name="MANO_RIGHT.pkl"):
        path = os.path.join(self.directory.name, name)
        with open(path, "wb") as stream:
            stream.write(data if isinstance(data, bytes) else pickled(data))
        return path

    def run_main(self, *args):
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = import_mano.main(list(args))
        return code, out.getvalue(), err.getvalue()

    def imported(self, side, *flags):
        out = os.path.join(self.directory.name, "mano_%s.tochhand" % side)
        code, stdout, stderr = self.run_main(
            self.write(synthetic_mano(side), "MANO_%s.pkl" % side.upper()), "--out", out, *flags)
        self.assertEqual(code, 0, stderr)
        self.assertIn("a %s hand, 779 vertices, 1554 faces" % side, stdout)
        return tochhand.read(out)

    def test_synthetic_mesh_matches_mano_counts(self):
        vertices, faces = synthetic_mesh()
        self.assertEqual(vertices.shape, (778, 3))
        self.assertEqual(faces.shape, (1538, 3))
        self.assertIsNotNone(tochhand.edge_problems(faces, 778))
        self.assertNotIn("chumpy", sys.modules)

    def assert_mano_arrays(self, model, plain):
        """The records hold what chumpy evaluates MANO's keys to, sealed with one vertex."""
        self.assertEqual(model["v_template"].shape, (779, 3))
        self.assertEqual(model["faces"].shape, (1554, 3))
        self.assertIsNone(tochhand.edge_problems(model["faces"], 779))
        self.assertGreater(tochhand.signed_volume(model["v_template"], model["faces"]), 0)
        np.testing.assert_array_equal(model["parents"],
                                      [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14])
        np.testing.assert_allclose(model["v_template"][:778], plain["v_template"], **STORED)
        np.testing.assert_allclose(model["weights"][:778], plain["weights"], **STORED)
        np.testing.assert_allclose(model["shapedirs"][:778], plain["shapedirs"], **STORED)
        np.testing.assert_allclose(model["posedirs"][:778], plain["posedirs"], **STORED)
        np.testing.assert_allclose(model["joint_regressor"][:, :778], plain["J_regressor"],
                                   rtol=1e-6, atol=1e-6)
        np.testing.assert_array_equal(model["joint_regressor"][:, 778], 0)
        np.testing.assert_allclose(model["hands_mean"], plain["hands_mean"], **STORED)
        np.testing.assert_allclose(model["hands_components"], plain["hands_components"],
                                   rtol=1e-6, atol=1e-6)
        for row, vertex in enumerate(import_mano.TIP_VERTICES):
            expected = np.zeros(779)
            expected[vertex] = 1
            np.testing.assert_array_equal(model["tip_regressor"][row], expected)

        fan = model["faces"][1538:]
        rim = np.unique(fan[fan != 778])
        self.assertEqual(len(rim), 16)
        self.assertTrue(np.all(np.any(fan == 778, axis=1)))
        for name, key in (("v_template", "v_template"), ("weights", "weights"),
                          ("shapedirs", "shapedirs"), ("posedirs", "posedirs")):
            np.testing.assert_allclose(model[name][778], plain[key][rim].mean(axis=0),
                                       rtol=1e-6, atol=1e-6)

    def test_import_right(self):
        model = self.imported("right")
        plain = mano_arrays("right")
        self.assert_mano_arrays(model, plain)
        self.assertNotIn("side", model)
        self.assertEqual(tochhand.side(model), "right")
        np.testing.assert_array_equal(model["faces"][:1538], plain["f"])
        self.assertIn("MANO right hand", model["source"])
        self.assertNotIn("chumpy", sys.modules)

        vertices, keypoints = tochhand.pose(model, np.zeros(48), np.zeros(10), np.zeros(3))
        np.testing.assert_allclose(vertices, model["v_template"], atol=1e-9)
        tips = model["v_template"][list(import_mano.TIP_VERTICES)]
        np.testing.assert_allclose(keypoints[16:], tips, atol=1e-9)

    def test_import_left_keeps_mano_s_own_left_model(self):
        model = self.imported("left")
        plain = mano_arrays("left")
        self.assert_mano_arrays(model, plain)
        np.testing.assert_array_equal(model["side"], [tochhand.SIDE_LEFT])
        self.assertEqual(tochhand.side(model), "left")
        # MPI's triangles wind inwards on the left surface here; the importer turns them.
        np.testing.assert_array_equal(model["faces"][:1538], plain["f"][:, ::-1])
        self.assertIn("MANO left hand", model["source"])
        # Not the mirrored right model: its own shape blend shapes and mean pose.
        right = mano_arrays("right")
        self.assertGreater(np.abs(plain["shapedirs"] - right["shapedirs"] * [[-1], [1], [1]])
                           .max(), 1e-3)
        self.assertGreater(np.abs(plain["hands_mean"].reshape(15, 3) * [1, -1, -1]
                                  - right["hands_mean"].reshape(15, 3)).max(), 0.01)

    def test_side_flag_is_checked_against_the_geometry(self):
        self.imported("left", "--side", "left")
        self.imported("right", "--side", "right")
        code, _, stderr = self.run_main(self.write(synthetic_mano("right")), "--out",
                                        os.path.join(self.directory.name, "x"), "--side", "left")
        self.assertEqual(code, 1)
        self.assertIn("MANO_RIGHT.pkl is a right hand (from the fingers' curl in MANO's mean "
                      "pose), but --side says left", stderr)
        self.assertFalse(os.path.exists(os.path.join(self.directory.name, "x")))

    def test_side_from_the_thumb_without_a_mean_pose(self):
        for side in ("right", "left"):
            plain = mano_arrays(side)
            joints = plain["J_regressor"] @ plain["v_template"]
            found, cue = import_mano.infer_side(plain["v_template"], joints,
                                                np.array(PARENTS))
            self.assertEqual((found, cue), (side, "the thumb's side of the palm"))
            found, _ = import_mano.infer_side(plain["v_template"], joints,
                                              np.array(PARENTS), plain["hands_mean"])
            self.assertEqual(found, side)

    def test_a_flat_thumb_and_no_mean_pose_need_the_side_flag(self):
        plain = mano_arrays("right")
        joints = plain["J_regressor"] @ plain["v_template"]
        joints[13:, 1] = 0.0
        vertices = plain["v_template"].copy()
        vertices[import_mano.TIP_VERTICES[0], 1] = 0.0
        with self.assertRaisesRegex(import_mano.MANOImportError,
                                    r"cannot tell the side .* pass --side right or --side left"):
            import_mano.infer_side(vertices, joints, np.array(PARENTS))

    def assert_fails(self, path, fragment):
        code, _, stderr = self.run_main(path, "--out", os.path.join(self.directory.name, "x"))
        self.assertEqual(code, 1)
        self.assertIn(fragment, stderr)
        self.assertFalse(os.path.exists(os.path.join(self.directory.name, "x")))

    def test_not_a_pickle(self):
        self.assert_fails(self.write(b"this is not a pickle at all\n", "bad.pkl"),
                          "is not a readable MANO pickle")

    def test_refuses_code_in_the_pickle(self):
        self.assert_fails(self.write(pickle.dumps({"v_template": os.getcwd}), "evil.pkl"),
                          "refusing to load")

    def test_not_a_dict(self):
        self.assert_fails(self.write(pickle.dumps([1, 2, 3]), "list.pkl"), "expected MANO's dict")

    def test_missing_file(self):
        self.assert_fails(os.path.join(self.directory.name, "absent.pkl"), "No such file")

    def test_missing_key(self):
        self.assert_fails(self.write(synthetic_mano(drop="J_regressor")),
                          "lacks MANO key 'J_regressor'")

    def test_wrong_shape(self):
        self.assert_fails(self.write(synthetic_mano(reshape=("shapedirs", (778, 3, 9)))),
                          "'shapedirs' has shape [778, 3, 9], expected [778, 3, 10]")

    def test_mesh_must_have_one_hole(self):
        _, faces = synthetic_mesh()
        self.assertEqual(len(import_mano.boundary_loop(faces)), 16)
        far = int(np.argmax(faces.max(axis=1)))
        with self.assertRaisesRegex(import_mano.MANOImportError, "more than one boundary loop"):
            import_mano.boundary_loop(np.delete(faces, far, axis=0))
        closed = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5],
                           [3, 1, 5], [0, 3, 5]])
        with self.assertRaisesRegex(import_mano.MANOImportError, "no boundary"):
            import_mano.boundary_loop(closed)

    def test_pca_records_are_optional_and_checked(self):
        source = synthetic_mano()
        del source["hands_mean"], source["hands_components"]
        out = os.path.join(self.directory.name, "plain.tochhand")
        code, stdout, stderr = self.run_main(self.write(source), "--out", out)
        self.assertEqual(code, 0, stderr)
        self.assertIn("a right hand", stdout)
        model = tochhand.read(out)
        self.assertNotIn("hands_mean", model)
        self.assertNotIn("hands_components", model)
        self.assertIn("the thumb's side of the palm", model["source"])
        self.assert_fails(self.write(synthetic_mano(reshape=("hands_components", (45, 44)))),
                          "'hands_components' has shape [45, 44]")


class ChumpyEvaluationTest(unittest.TestCase):
    """Each chumpy class the importer evaluates, pickled under chumpy's names and read back, gives
    what chumpy's `compute_r` gives (written here with numpy)."""

    def evaluated(self, value):
        with tempfile.NamedTemporaryFile(suffix=".pkl") as stream:
            stream.write(pickled({"value": value}))
            stream.flush()
            data = import_mano.load_pickle(stream.name)
        self.assertNotIn("chumpy", sys.modules)
        return import_mano.to_array("value", data["value"])

    def test_every_supported_class(self):
        rng = np.random.default_rng(11)
        a = rng.normal(size=(4, 3, 5))
        b = rng.normal(size=(4, 3, 5))
        m = rng.normal(size=(6, 4))
        v = rng.normal(size=(4, 3))
        w = rng.normal(size=(9, 12))
        idxs = rng.choice(a.size, 12, replace=False)
        cases = [
            (Ch(a), a),
            (chumpy("chumpy.reordering.Select", a=Ch(a), idxs=idxs, preferred_shape=(3, 4)),
             a.ravel()[idxs].reshape(3, 4)),
            (chumpy("chumpy.reordering.Select", a=Ch(a), idxs=idxs), a.ravel()[idxs]),
            (chumpy("chumpy.reordering.Reshape", a=Ch(a), newshape=(-1,)), a.ravel()),
            (chumpy("chumpy.reordering.Reshape", a=Ch(a), newshape=(12, 5)), a.reshape(12, 5)),
            (chumpy("chumpy.reordering.transpose", a=Ch(a), axes=(2, 0, 1)),
             a.transpose(2, 0, 1)),
            (chumpy("chumpy.reordering.transpose", a=Ch(a), axes=None), a.T),
            (chumpy("chumpy.reordering.Concatenate", dterms=["m0", "m1"], m0=Ch(a), m1=Ch(b),
                    axis=2), np.concatenate([a, b], axis=2)),
            (chumpy("chumpy.ch_ops.add", a=Ch(a), b=Ch(b)), a + b),
            (chumpy("chumpy.ch_ops.subtract", a=Ch(a), b=Ch(2.0)), a - 2.0),
            (chumpy("chumpy.ch_ops.multiply", a=Ch(a), b=Ch(b[0])), a * b[0]),
            (chumpy("chumpy.ch_ops.divide", x1=Ch(a), x2=Ch(b + 5)), a / (b + 5)),
            (chumpy("chumpy.ch_ops.negative", x=Ch(a)), -a),
            (chumpy("chumpy.ch_ops.dot", a=Ch(m), b=Ch(v)), m @ v),
            # chumpy's MatVecMult multiplies the raveled vector, then takes the vector's columns.
            (chumpy("chumpy.ch.MatVecMult", mtx=w, vec=Ch(v)), (w @ v.ravel()).reshape(-1, 3)),
            (chumpy("chumpy.ch.MatVecMult", mtx=m, vec=Ch(v[:, 0])), m @ v[:, 0]),
        ]
        for value, expected in cases:
            with self.subTest(type(value).__module__ + "." + type(value).__name__):
                got = self.evaluated(value)
                self.assertEqual(got.shape, expected.shape)
                np.testing.assert_array_equal(got, expected)

    def test_nested_and_shared_objects(self):
        rng = np.random.default_rng(12)
        x = rng.normal(size=(5, 3))
        shared = Ch(x)
        # shapedirs-like: a Select of a Reshape of a sum that uses one Ch twice.
        total = chumpy("chumpy.ch_ops.add", a=shared,
                       b=chumpy("chumpy.ch_ops.negative", x=shared))
        twice = chumpy("chumpy.ch_ops.add", a=shared, b=shared)
        nested = chumpy("chumpy.reordering.Select",
                        a=chumpy("chumpy.reordering.Reshape", a=twice, newshape=(15,)),
                        idxs=np.array([14, 0, 7]), preferred_shape=(3,))
        np.testing.assert_array_equal(self.evaluated(total), np.zeros((5, 3)))
        np.testing.assert_array_equal(self.evaluated(nested), (2 * x).ravel()[[14, 0, 7]])

    def test_an_unsupported_class_names_itself_and_the_key(self):
        value = chumpy("chumpy.ch_ops.sin", x=Ch(np.zeros(3)))
        with self.assertRaisesRegex(import_mano.MANOImportError,
                                    r"'value' is a chumpy chumpy\.ch_ops\.sin, which this "
                                    r"importer does not evaluate"):
            self.evaluated(value)
        inner = chumpy("chumpy.ch_ops.add", a=Ch(np.zeros(3)), b=value)
        with self.assertRaisesRegex(import_mano.MANOImportError, r"'value\.b' is a chumpy "
                                                                 r"chumpy\.ch_ops\.sin"):
            self.evaluated(inner)

    def test_a_missing_attribute_is_named(self):
        value = chumpy("chumpy.reordering.Select", a=Ch(np.zeros(3)))
        with self.assertRaisesRegex(import_mano.MANOImportError,
                                    r"'value' is a chumpy chumpy\.reordering\.Select that lacks "
                                    r"its 'idxs'"):
            self.evaluated(value)

    def test_attributes_that_do_not_evaluate_are_named(self):
        value = chumpy("chumpy.reordering.Reshape", a=Ch(np.zeros(6)), newshape=(4,))
        with self.assertRaisesRegex(import_mano.MANOImportError,
                                    r"'value' is a chumpy chumpy\.reordering\.Reshape whose "
                                    r"pickled attributes do not evaluate"):
            self.evaluated(value)


if __name__ == "__main__":
    unittest.main()
