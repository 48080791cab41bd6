"""The embedded default hand data/hand/webxr_right.tochhand (see docs/HAND_MODEL.md).

CommittedFileTest always runs. RederiveTest re-derives the file from the WebXR package's
right.glb (found through $TOCH_WEBXR_GLB or .cache/webxr/package/dist/profiles/generic-hand/) and
is skipped when the glb is absent.
"""

import contextlib
import io
import os
import unittest

import numpy as np

import helpers
import tochhand

MODEL_PATH = os.path.join(helpers.REPO, "data", "hand", "webxr_right.tochhand")
CACHED_GLB = os.path.join(helpers.REPO, ".cache", "webxr", "package", "dist", "profiles",
                          "generic-hand", "right.glb")
INDEX, MIDDLE, PINKY, RING, THUMB = 1, 4, 7, 10, 13
BASES = (THUMB, INDEX, MIDDLE, RING, PINKY)  # the tip order


def find_glb():
    path = os.environ.get("TOCH_WEBXR_GLB") or CACHED_GLB
    return path if os.path.isfile(path) else None


class CommittedFileTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.model = tochhand.read(MODEL_PATH)
        cls.vertices = cls.model["v_template"].astype(np.float64)
        cls.joints = cls.model["joint_regressor"].astype(np.float64) @ cls.vertices
        cls.tips = cls.model["tip_regressor"].astype(np.float64) @ cls.vertices

    def shaped(self, component, beta=1.0):
        betas = np.zeros(10)
        betas[component] = beta
        vertices = self.vertices + self.model["shapedirs"].astype(np.float64) @ betas
        return (vertices, self.model["joint_regressor"].astype(np.float64) @ vertices,
                self.model["tip_regressor"].astype(np.float64) @ vertices)

    def test_mesh(self):
        self.assertEqual(self.model["v_template"].shape, (1159, 3))
        self.assertEqual(self.model["faces"].shape, (2314, 3))
        self.assertIsNone(tochhand.edge_problems(self.model["faces"], 1159))
        self.assertGreater(tochhand.signed_volume(self.vertices, self.model["faces"]), 0)
        self.assertNotIn("posedirs", self.model)

    def test_skeleton_and_weights(self):
        np.testing.assert_array_equal(self.model["parents"],
                                      [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14])
        weights = self.model["weights"].astype(np.float64)
        self.assertEqual(weights.shape, (1159, 16))
        np.testing.assert_allclose(weights.sum(axis=1), 1, atol=1e-5)
        self.assertGreaterEqual(weights.min(), 0)
        self.assertTrue(np.all(weights.max(axis=0) > 0.5), "every joint skins some vertices")

    def test_provenance(self):
        self.assertIn("@webxr-input-profiles/assets@1.0.20", self.model["source"])
        self.assertIn("Copyright (c) 2019 Amazon", self.model["license"])
        self.assertIn("MIT License", self.model["license"])

    def test_zero_pose_reproduces_the_template(self):
        vertices, keypoints = tochhand.pose(self.model, np.zeros(48), np.zeros(10), np.zeros(3))
        np.testing.assert_allclose(vertices, self.vertices, atol=1e-7)
        np.testing.assert_allclose(keypoints[:16], self.joints, atol=1e-7)
        np.testing.assert_allclose(keypoints[16:], self.tips, atol=1e-7)

    def test_orientation(self):
        np.testing.assert_allclose(self.joints[0], 0, atol=1e-6)
        middle = self.joints[MIDDLE]
        self.assertLess(middle[0], -0.05)
        np.testing.assert_allclose(middle[1:], 0, atol=1e-6)
        # Fingers along -x, flat: each finger's joints and tip share the knuckle's y.
        for base, tip in zip(BASES[1:], self.tips[1:]):
            chain = np.vstack([self.joints[base:base + 3], tip])
            self.assertTrue(np.all(np.diff(chain[:, 0]) < 0))
            np.testing.assert_allclose(chain[:, 1], chain[0, 1], atol=1e-6)
        # Thumb on +z, index on the thumb's side of the pinky; the thumb hangs below the palm.
        self.assertGreater(self.tips[0, 2], 0.03)
        self.assertGreater(self.joints[INDEX, 2], self.joints[MIDDLE, 2])
        self.assertGreater(self.joints[MIDDLE, 2], self.joints[RING, 2])
        self.assertGreater(self.joints[RING, 2], self.joints[PINKY, 2])
        self.assertLess(self.tips[0, 1], -0.03)
        # The thumb's chain is straight.
        chain = np.vstack([self.joints[THUMB:THUMB + 3], self.tips[0]])
        directions = np.diff(chain, axis=0)
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        np.testing.assert_allclose(directions @ directions[0], 1, atol=1e-6)

    def test_flexion_about_positive_z_curls_towards_the_palm(self):
        pose = np.zeros(48)
        pose[3 * INDEX + 2:3 * (INDEX + 3):3] = 0.6
        vertices, keypoints = tochhand.pose(self.model, pose, np.zeros(10), np.zeros(3))
        tip = keypoints[17]
        self.assertLess(tip[1], self.tips[1, 1] - 0.03)
        # The tip follows the distal bone: its distance to the distal joint is kept.
        self.assertAlmostEqual(np.linalg.norm(tip - keypoints[INDEX + 2]),
                               np.linalg.norm(self.tips[1] - self.joints[INDEX + 2]), places=6)
        pose[3 * INDEX + 2:3 * (INDEX + 3):3] = -0.6
        _, keypoints = tochhand.pose(self.model, pose, np.zeros(10), np.zeros(3))
        self.assertGreater(keypoints[17, 1], self.tips[1, 1] + 0.03)
        faces = self.model["faces"]
        self.assertGreater(tochhand.signed_volume(vertices, faces), 0)

    def test_shape_size_and_thickness(self):
        extent = np.ptp(self.vertices, axis=0)
        vertices, joints, tips = self.shaped(0)
        np.testing.assert_allclose(np.ptp(vertices, axis=0) / extent, 1.06, atol=1e-4)
        np.testing.assert_allclose(joints, 1.06 * self.joints, atol=1e-5)
        vertices, _, _ = self.shaped(3)
        np.testing.assert_allclose(np.ptp(vertices, axis=0) / extent, [1, 1.08, 1], atol=1e-4)

    def test_shape_palm_width_and_length(self):
        vertices, joints, _ = self.shaped(1)
        spread = joints[INDEX, 2] - joints[PINKY, 2]
        self.assertAlmostEqual(spread / (self.joints[INDEX, 2] - self.joints[PINKY, 2]), 1.05,
                               delta=0.005)
        np.testing.assert_allclose(joints[:, :2], self.joints[:, :2], atol=2e-4)
        vertices, joints, tips = self.shaped(2)
        self.assertAlmostEqual(joints[MIDDLE, 0] / self.joints[MIDDLE, 0], 1.05, delta=0.005)
        # The fingers are carried along unchanged.
        np.testing.assert_allclose(tips[2] - joints[MIDDLE], self.tips[2] - self.joints[MIDDLE],
                                   atol=3e-4)

    def test_shape_digit_lengths(self):
        rest_lengths = np.linalg.norm(self.tips - self.joints[list(BASES)], axis=1)
        for c in range(5):
            _, joints, tips = self.shaped(4 + c)
            lengths = np.linalg.norm(tips - joints[list(BASES)], axis=1)
            expected = np.ones(5)
            expected[c] = 1.06
            np.testing.assert_allclose(lengths / rest_lengths, expected, atol=0.01,
                                       err_msg="component %d" % (4 + c))

    def test_shape_girth(self):
        weights = self.model["weights"]
        axis = self.tips[2] - self.joints[MIDDLE]
        axis /= np.linalg.norm(axis)
        ring = weights[:, MIDDLE + 1] > 0.95

        def mean_radius(vertices, joints):
            offset = vertices[ring] - joints[MIDDLE]
            return np.linalg.norm(offset - np.outer(offset @ axis, axis), axis=1).mean()

        vertices, joints, tips = self.shaped(9)
        ratio = mean_radius(vertices, joints) / mean_radius(self.vertices, self.joints)
        self.assertAlmostEqual(ratio, 1.08, delta=0.01)
        np.testing.assert_allclose(np.linalg.norm(tips - joints[list(BASES)], axis=1),
                                   np.linalg.norm(self.tips - self.joints[list(BASES)], axis=1),
                                   atol=2e-4)

    def test_shapes_keep_every_face_oriented(self):
        faces = self.model["faces"]
        rest = tochhand.face_normals(self.vertices, faces)
        shapedirs = self.model["shapedirs"].astype(np.float64)
        rng = np.random.default_rng(11)
        for betas in np.concatenate([np.eye(10) * 3, -np.eye(10) * 3,
                                     rng.uniform(-3, 3, (200, 10))]):
            normals = tochhand.face_normals(self.vertices + shapedirs @ betas, faces)
            self.assertGreater(np.einsum("ij,ij->i", normals, rest).min(), 0, betas)


@unittest.skipIf(find_glb() is None, "the WebXR right.glb is not available (set TOCH_WEBXR_GLB or "
                 "unpack `npm pack @webxr-input-profiles/assets@1.0.20` into .cache/webxr/)")
class RederiveTest(unittest.TestCase):
    def test_rederived_model_matches_the_committed_file(self):
        import convert_webxr_hand
        out = io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            code = convert_webxr_hand.main(["--glb", find_glb(), "--check", MODEL_PATH])
        self.assertEqual(code, 0, out.getvalue())


if __name__ == "__main__":
    unittest.main()
