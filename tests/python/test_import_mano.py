"""scripts/import_mano.py on a synthetic pickle with MANO's keys and shapes (no MANO data)."""

import contextlib
import io
import os
import pickle
import sys
import tempfile
import types
import unittest

import numpy as np
import scipy.sparse
import scipy.spatial

import helpers  # noqa: F401  (puts scripts/ on the path)
import import_mano
import tochhand


def fake_chumpy_class():
    """A class pickled as chumpy.ch.Ch, with a state like chumpy's (its __dict__ with 'x')."""
    class Ch:
        def __init__(self, x):
            self.x = np.asarray(x, dtype=np.float64)
            self._dirty_vars = set()
            self._itr = None
            self._make_dense = False

        def __getstate__(self):
            return dict(self.__dict__)

    Ch.__module__ = "chumpy.ch"
    Ch.__qualname__ = "Ch"
    return Ch


def synthetic_mesh():
    """A sphere of 778 vertices and 1538 counter-clockwise triangles with one 16-vertex hole."""
    ring = [[np.sin(0.3) * np.cos(a), np.sin(0.3) * np.sin(a), np.cos(0.3)]
            for a in np.linspace(0, 2 * np.pi, 16, endpoint=False)]
    rest = []
    i = 0
    while len(rest) < 779 - 17:
        z = 1 - 2 * (i + 0.5) / 1400
        a = i * np.pi * (3 - np.sqrt(5))
        if z < np.cos(0.6):
            r = np.sqrt(1 - z * z)
            rest.append([r * np.cos(a), r * np.sin(a), z])
        i += 1
    points = np.array([[0, 0, 1]] + ring + rest) * 0.05
    faces = scipy.spatial.ConvexHull(points).simplices
    normals = np.cross(points[faces[:, 1]] - points[faces[:, 0]],
                       points[faces[:, 2]] - points[faces[:, 0]])
    inward = np.einsum("ij,ij->i", normals, points[faces].mean(axis=1)) < 0
    faces[inward] = faces[inward][:, ::-1]
    faces = faces[~np.any(faces == 0, axis=1)] - 1
    return points[1:], faces


def synthetic_mano(drop=None, reshape=None):
    vertices, faces = synthetic_mesh()
    rng = np.random.default_rng(3)
    weights = rng.uniform(0, 1, (778, 16))
    weights /= weights.sum(axis=1, keepdims=True)
    regressor = np.zeros((16, 778))
    for j in range(16):
        regressor[j, rng.choice(778, 8, replace=False)] = 1 / 8
    kintree = np.array([[4294967295, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14],
                        list(range(16))], dtype=np.int64)
    Ch = fake_chumpy_class()
    data = {
        "v_template": vertices,
        "f": faces.astype(np.uint32),
        "weights": Ch(weights),
        "posedirs": rng.normal(0, 1e-4, (778, 3, 135)),
        "shapedirs": Ch(rng.normal(0, 1e-3, (778, 3, 10))),
        "J_regressor": scipy.sparse.csc_matrix(regressor),
        "kintree_table": kintree,
        "J": Ch(regressor @ vertices),
        "bs_style": "lbs",
        "bs_type": "lrotmin",
        "hands_components": rng.normal(size=(45, 45)),
        "hands_mean": rng.normal(0, 0.1, 45),
    }
    if drop:
        del data[drop]
    if reshape:
        key, shape = reshape
        data[key] = np.zeros(shape)
    return data


def pickled(data):
    """Pickles `data` with `chumpy.ch` resolvable, then forgets the fake module again."""
    modules = {"chumpy": types.ModuleType("chumpy"), "chumpy.ch": types.ModuleType("chumpy.ch")}
    modules["chumpy.ch"].Ch = next(v for v in data.values() if type(v).__name__ == "Ch").__class__
    saved = {name: sys.modules.get(name) for name in modules}
    sys.modules.update(modules)
    try:
        return pickle.dumps(data, protocol=2)
    finally:
        for name, module in saved.items():
            if module is None:
                del sys.modules[name]
            else:
                sys.modules[name] = module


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

    def test_synthetic_mesh_matches_mano_counts(self):
        vertices, faces = synthetic_mesh()
        self.assertEqual(vertices.shape, (778, 3))
        self.assertEqual(faces.shape, (1538, 3))
        self.assertIsNotNone(tochhand.edge_problems(faces, 778))
        self.assertNotIn("chumpy", sys.modules)

    def test_import(self):
        source = synthetic_mano()
        out = os.path.join(self.directory.name, "mano.tochhand")
        code, stdout, stderr = self.run_main(self.write(source), "--out", out)
        self.assertEqual(code, 0, stderr)
        self.assertIn("779 vertices, 1554 faces", stdout)
        model = tochhand.read(out)
        self.assertEqual(model["v_template"].shape, (779, 3))
        self.assertEqual(model["faces"].shape, (1554, 3))
        self.assertIsNone(tochhand.edge_problems(model["faces"], 779))
        self.assertGreater(tochhand.signed_volume(model["v_template"], model["faces"]), 0)
        self.assertEqual(model["weights"].shape, (779, 16))
        self.assertEqual(model["shapedirs"].shape, (779, 3, 10))
        self.assertEqual(model["posedirs"].shape, (779, 3, 135))
        self.assertEqual(model["joint_regressor"].shape, (16, 779))
        self.assertEqual(model["tip_regressor"].shape, (5, 779))
        np.testing.assert_array_equal(model["parents"],
                                      [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14])
        np.testing.assert_array_equal(model["faces"][:1538], source["f"])
        np.testing.assert_allclose(model["v_template"][:778], source["v_template"], atol=1e-7)

        rim = np.unique(model["faces"][1538:][model["faces"][1538:] != 778])
        self.assertEqual(len(rim), 16)
        self.assertTrue(np.all(np.any(model["faces"][1538:] == 778, axis=1)))
        np.testing.assert_allclose(model["v_template"][778],
                                   source["v_template"][rim].mean(axis=0), atol=1e-7)
        np.testing.assert_allclose(model["weights"][778],
                                   source["weights"].x[rim].mean(axis=0), atol=1e-6)
        np.testing.assert_allclose(model["shapedirs"][778],
                                   source["shapedirs"].x[rim].mean(axis=0), atol=1e-7)
        np.testing.assert_allclose(model["posedirs"][778],
                                   source["posedirs"][rim].mean(axis=0), atol=1e-7)

        np.testing.assert_allclose(model["joint_regressor"][:, :778],
                                   source["J_regressor"].toarray(), atol=1e-7)
        np.testing.assert_array_equal(model["joint_regressor"][:, 778], 0)
        np.testing.assert_allclose(model["hands_mean"], source["hands_mean"], atol=1e-7)
        np.testing.assert_allclose(model["hands_components"], source["hands_components"],
                                   rtol=1e-6, atol=1e-6)
        for row, vertex in enumerate(import_mano.TIP_VERTICES):
            expected = np.zeros(779)
            expected[vertex] = 1
            np.testing.assert_array_equal(model["tip_regressor"][row], expected)
        self.assertNotIn("chumpy", sys.modules)

        vertices, keypoints = tochhand.pose(model, np.zeros(48), np.zeros(10), np.zeros(3))
        np.testing.assert_allclose(vertices, model["v_template"], atol=1e-9)
        tips = model["v_template"][list(import_mano.TIP_VERTICES)]
        np.testing.assert_allclose(keypoints[16:], tips, atol=1e-9)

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
        code, _, stderr = self.run_main(self.write(source), "--out", out)
        self.assertEqual(code, 0, stderr)
        model = tochhand.read(out)
        self.assertNotIn("hands_mean", model)
        self.assertNotIn("hands_components", model)
        self.assert_fails(self.write(synthetic_mano(reshape=("hands_components", (45, 44)))),
                          "'hands_components' has shape [45, 44]")

    def test_chumpy_expression_is_rejected_clearly(self):
        stand_in = import_mano._Unpickler(io.BytesIO(b""), encoding="latin1").find_class(
            "chumpy.reordering", "Select")()
        stand_in.__setstate__({"a": None, "idxs": None})
        with self.assertRaisesRegex(import_mano.MANOImportError, "chumpy chumpy.reordering.Select"):
            import_mano.to_array("shapedirs", stand_in)

if __name__ == "__main__":
    unittest.main()
