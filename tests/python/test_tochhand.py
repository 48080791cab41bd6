"""The .tochhand container (scripts/tochhand.py): round trip, validation, reference posing."""

import os
import struct
import tempfile
import unittest

import numpy as np

import helpers  # noqa: F401  (puts scripts/ on the path)
import tochhand

# A closed octahedron, counter-clockwise from outside.
OCTAHEDRON_VERTICES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1],
                                [0, 0, -1]], dtype=np.float32) * 0.01
OCTAHEDRON_FACES = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5],
                             [3, 1, 5], [0, 3, 5]], dtype=np.int32)
MANO_PARENTS = np.array([-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14], dtype=np.int32)


def small_model(with_posedirs=False):
    rng = np.random.default_rng(7)
    v = len(OCTAHEDRON_VERTICES)
    weights = rng.uniform(0, 1, (v, 16)).astype(np.float32)
    weights /= weights.sum(axis=1, keepdims=True)
    joint_regressor = np.full((16, v), 1.0 / v, dtype=np.float32)
    tip_regressor = np.zeros((5, v), dtype=np.float32)
    tip_regressor[np.arange(5), np.arange(5)] = 1
    model = {
        "v_template": OCTAHEDRON_VERTICES.copy(),
        "faces": OCTAHEDRON_FACES.copy(),
        "weights": weights,
        "parents": MANO_PARENTS.copy(),
        "shapedirs": rng.normal(0, 1e-3, (v, 3, 10)).astype(np.float32),
        "joint_regressor": joint_regressor,
        "tip_regressor": tip_regressor,
        "source": "unit test octahedron",
        "license": "CC0 \u2014 test data",
    }
    if with_posedirs:
        model["posedirs"] = rng.normal(0, 1e-4, (v, 3, 135)).astype(np.float32)
    return model


def raw_record(name, dtype, shape, payload, reserved=0):
    raw = name.encode("ascii")
    return (struct.pack("<I", len(raw)) + raw + struct.pack("<BBH", dtype, len(shape), reserved)
            + struct.pack("<%dI" % len(shape), *shape) + payload)


def raw_file(records, version=1, magic=tochhand.MAGIC):
    return magic + struct.pack("<II", version, len(records)) + b"".join(records)


def model_records(model, skip=()):
    """The records of `model` as raw bytes, one per record, in the writer's layout."""
    data = tochhand.dumps(model)
    records, offset = [], 16
    for _ in range(struct.unpack_from("<I", data, 12)[0]):
        (n,) = struct.unpack_from("<I", data, offset)
        dtype, ndim, _ = struct.unpack_from("<BBH", data, offset + 4 + n)
        shape = struct.unpack_from("<%dI" % ndim, data, offset + 8 + n)
        end = offset + 8 + n + 4 * ndim + int(np.prod(shape)) * (1 if dtype == 3 else 4)
        name = data[offset + 4:offset + 4 + n].decode()
        if name not in skip:
            records.append(data[offset:end])
        offset = end
    return records


class RoundTripTest(unittest.TestCase):
    def assert_same(self, a, b):
        self.assertEqual(sorted(a), sorted(b))
        for name in a:
            if isinstance(a[name], str):
                self.assertEqual(a[name], b[name])
            else:
                self.assertEqual(np.asarray(a[name]).shape, b[name].shape, name)
                np.testing.assert_array_equal(np.asarray(a[name]), b[name], err_msg=name)

    def test_round_trip_through_a_file(self):
        for with_posedirs in (False, True):
            model = small_model(with_posedirs)
            with tempfile.TemporaryDirectory() as directory:
                path = os.path.join(directory, "m.tochhand")
                tochhand.write(path, model)
                loaded = tochhand.read(path)
            self.assert_same(model, loaded)
            self.assertEqual(loaded["v_template"].dtype, np.float32)
            self.assertEqual(loaded["faces"].dtype, np.int32)

    def test_layout_of_header_and_first_record(self):
        data = tochhand.dumps(small_model())
        self.assertEqual(data[:8], b"TOCHHAND")
        self.assertEqual(struct.unpack_from("<II", data, 8), (1, 9))
        self.assertEqual(struct.unpack_from("<I", data, 16), (len("v_template"),))
        self.assertEqual(data[20:30], b"v_template")
        self.assertEqual(struct.unpack_from("<BBHII", data, 30), (1, 2, 0, 6, 3))
        np.testing.assert_array_equal(np.frombuffer(data, "<f4", 18, 42).reshape(6, 3),
                                      OCTAHEDRON_VERTICES)

    def test_writing_is_deterministic(self):
        self.assertEqual(tochhand.dumps(small_model()), tochhand.dumps(small_model()))

    def test_unknown_records_are_skipped(self):
        extra = raw_record("future_thing", 1, (2, 2), np.arange(4, dtype="<f4").tobytes())
        loaded = tochhand.loads(raw_file(model_records(small_model()) + [extra]))
        self.assertNotIn("future_thing", loaded)
        self.assertIn("v_template", loaded)

    def test_side_record(self):
        model = small_model()
        self.assertEqual(tochhand.side(model), "right")
        self.assertNotIn(b"side", tochhand.dumps(model))
        model["side"] = np.array([tochhand.SIDE_LEFT], dtype=np.int32)
        loaded = tochhand.loads(tochhand.dumps(model))
        np.testing.assert_array_equal(loaded["side"], [1])
        self.assertEqual(tochhand.side(loaded), "left")
        model["side"] = np.array([2], dtype=np.int32)
        with self.assertRaisesRegex(tochhand.TochHandError,
                                    r"record 'side' is 2, expected 0 \(right\) or 1 \(left\)"):
            tochhand.dumps(model)
        model["side"] = np.array([1, 0], dtype=np.int32)
        with self.assertRaisesRegex(tochhand.TochHandError, "record 'side' has shape"):
            tochhand.dumps(model)


class ValidationTest(unittest.TestCase):
    def assert_rejected(self, data, fragment):
        with self.assertRaises(tochhand.TochHandError) as caught:
            tochhand.loads(data)
        self.assertIn(fragment, str(caught.exception))

    def assert_model_rejected(self, model, fragment):
        with self.assertRaises(tochhand.TochHandError) as caught:
            tochhand.dumps(model)
        self.assertIn(fragment, str(caught.exception))

    def test_wrong_magic(self):
        self.assert_rejected(b"NOTAHAND" + tochhand.dumps(small_model())[8:], "wrong magic")

    def test_unknown_version(self):
        self.assert_rejected(raw_file(model_records(small_model()), version=2), "version 2")

    def test_truncated_file(self):
        data = tochhand.dumps(small_model())
        for cut in (4, 12, 20, 40, len(data) - 1):
            self.assert_rejected(data[:cut], "truncated" if cut >= 8 else "magic")

    def test_trailing_bytes(self):
        self.assert_rejected(tochhand.dumps(small_model()) + b"\0", "trailing")

    def test_missing_required_record(self):
        self.assert_rejected(raw_file(model_records(small_model(), skip=("weights",))),
                             "missing required record 'weights'")

    def test_wrong_dtype(self):
        records = model_records(small_model(), skip=("faces",))
        records.append(raw_record("faces", 1, (8, 3), OCTAHEDRON_FACES.astype("<f4").tobytes()))
        self.assert_rejected(raw_file(records), "record 'faces' has dtype f32, expected i32")

    def test_unknown_dtype_and_reserved(self):
        bad = raw_record("whatever", 9, (1,), b"\0")
        self.assert_rejected(raw_file(model_records(small_model()) + [bad]), "unknown dtype 9")
        bad = raw_record("whatever", 1, (1,), b"\0" * 4, reserved=1)
        self.assert_rejected(raw_file(model_records(small_model()) + [bad]), "reserved")

    def test_bad_dimension_count(self):
        bad = raw_record("whatever", 1, (1,) * 5, b"\0" * 4)
        self.assert_rejected(raw_file(model_records(small_model()) + [bad]), "5 dimensions")

    def test_duplicate_record(self):
        records = model_records(small_model())
        self.assert_rejected(raw_file(records + records[-1:]), "appears twice")

    def test_wrong_shape(self):
        model = small_model()
        model["shapedirs"] = model["shapedirs"][:, :, :8]
        self.assert_model_rejected(model, "'shapedirs' has shape [6, 3, 8], expected [6, 3, 10]")
        model = small_model()
        model["parents"] = model["parents"][:15]
        self.assert_model_rejected(model, "'parents' has shape [15]")

    def test_face_index_out_of_range(self):
        model = small_model()
        model["faces"][3, 1] = 6
        self.assert_model_rejected(model, "outside [0, 6)")

    def test_weight_row_not_summing_to_one(self):
        model = small_model()
        model["weights"][2, 0] += 0.01
        self.assert_model_rejected(model, "weights row 2 sums to")

    def test_regressor_row_not_summing_to_one(self):
        model = small_model()
        model["tip_regressor"][1] *= 2
        self.assert_model_rejected(model, "tip_regressor row 1 sums to 2")

    def test_bad_parents(self):
        model = small_model()
        model["parents"][5] = 6
        self.assert_model_rejected(model, "parents[5] = 6")
        model = small_model()
        model["parents"][0] = 0
        self.assert_model_rejected(model, "parents[0] must be -1")

    def test_open_and_inverted_surfaces(self):
        model = small_model()
        model["faces"] = model["faces"][:, ::-1].copy()
        self.assert_model_rejected(model, "signed volume")
        model = small_model()
        model["faces"][0] = model["faces"][0, ::-1]
        self.assert_model_rejected(model, "same direction")
        model = small_model()
        model["faces"] = np.vstack([model["faces"][:-1], model["faces"][:1]])
        self.assertIsNotNone(tochhand.edge_problems(model["faces"], 6))

    def test_non_finite_value(self):
        model = small_model()
        model["v_template"][0, 0] = np.nan
        self.assert_model_rejected(model, "non-finite")

    def test_text_must_be_text(self):
        model = small_model()
        model["source"] = np.zeros(3, dtype=np.float32)
        self.assert_model_rejected(model, "must be text")


class PoseTest(unittest.TestCase):
    def test_zero_pose_reproduces_the_template(self):
        model = small_model(with_posedirs=True)
        vertices, keypoints = tochhand.pose(model, np.zeros(48), np.zeros(10), np.zeros(3))
        np.testing.assert_allclose(vertices, model["v_template"], atol=1e-12)
        joints = model["joint_regressor"].astype(np.float64) @ model["v_template"]
        np.testing.assert_allclose(keypoints[:16], joints, atol=1e-12)
        np.testing.assert_allclose(keypoints[16:], model["v_template"][:5], atol=1e-12)

    def test_shape_and_translation(self):
        model = small_model()
        betas = np.linspace(-1, 1, 10)
        trans = np.array([0.1, -0.2, 0.3])
        vertices, keypoints = tochhand.pose(model, np.zeros(48), betas, trans)
        shaped = model["v_template"] + model["shapedirs"].astype(np.float64) @ betas
        np.testing.assert_allclose(vertices, shaped + trans, atol=1e-9)
        np.testing.assert_allclose(keypoints[16:], shaped[:5] + trans, atol=1e-9)

    def test_global_orientation_rotates_about_the_wrist_joint(self):
        model = small_model()
        pose = np.zeros(48)
        pose[:3] = [0, 0, np.pi / 2]
        vertices, keypoints = tochhand.pose(model, pose, np.zeros(10), np.zeros(3))
        rotation = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], dtype=np.float64)
        joint = model["joint_regressor"][0].astype(np.float64) @ model["v_template"]
        expected = (model["v_template"] - joint) @ rotation.T + joint
        np.testing.assert_allclose(vertices, expected, atol=1e-9)
        np.testing.assert_allclose(keypoints[:16], np.tile(joint, (16, 1)), atol=1e-9)

    def test_rodrigues(self):
        rotations = tochhand.rodrigues([[0, 0, 0], [np.pi, 0, 0], [0, 0.3, 0]])
        np.testing.assert_allclose(rotations[0], np.eye(3))
        np.testing.assert_allclose(rotations[1], np.diag([1, -1, -1]), atol=1e-12)
        c, s = np.cos(0.3), np.sin(0.3)
        np.testing.assert_allclose(rotations[2], [[c, 0, s], [0, 1, 0], [-s, 0, c]], atol=1e-12)


if __name__ == "__main__":
    unittest.main()
