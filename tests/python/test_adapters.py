"""The tracker adapters' conversions and input checks (clients/adapters/), without `toch`."""

import json
import os
import pickle
import struct
import tempfile
import unittest

import numpy as np
from scipy.spatial.transform import Rotation

import adapter_helpers
from adapter_helpers import run_adapter

import _common  # noqa: E402  (clients/adapters, put on the path by adapter_helpers)
import dataset  # noqa: E402
import hamer  # noqa: E402
import keypoints_csv  # noqa: E402
import leap  # noqa: E402
import leap_data  # noqa: E402
import loopback  # noqa: E402
import lzstring  # noqa: E402
import mediapipe  # noqa: E402


class TempDirTest(unittest.TestCase):
    def setUp(self):
        tmp = tempfile.TemporaryDirectory()
        self.addCleanup(tmp.cleanup)
        self.tmp = tmp.name

    def file(self, name, text):
        path = os.path.join(self.tmp, name)
        with open(path, "w") as out:
            out.write(text)
        return path

    def assertUserError(self, result, *fragments):
        """A clean error: exit status 2, the fragments in the message, no traceback."""
        self.assertEqual(result.returncode, 2, result.stdout + result.stderr)
        self.assertNotIn("Traceback", result.stderr)
        for fragment in fragments:
            self.assertIn(fragment, result.stderr)


class LZStringTest(unittest.TestCase):
    # Written by lz-string 1.5.0's compressToBase64.
    KNOWN = [("Hello, world!", "BIUwNmD2A0AEDukBOYAmBCIA"),
             ('{"frames":[1,2,3],"frames2":[1,2,3]} ünïcödé €',
              "N4IgZgTghgtgpgZxALgNoEYA0AmTBmAXU3GngWxQx3wIF8ACAH4DsB7gYwDeATAS/sA1BEA="),
             ("", "Q===")]

    def test_known_strings(self):
        for text, compressed in self.KNOWN:
            self.assertEqual(lzstring.decompress_from_base64(compressed), text)

    def test_bad_input_is_an_error(self):
        with self.assertRaisesRegex(lzstring.LZStringError, "not a base64 digit"):
            lzstring.decompress_from_base64("BIUw*mD2")
        with self.assertRaisesRegex(lzstring.LZStringError, "cut short"):
            lzstring.decompress_from_base64("BIUwNmD2A0AE")

    def test_a_leap_recording_decodes_to_its_frames(self):
        document = leap.read_document(leap_data.path("wave"))
        self.assertEqual(document["metadata"]["frames"], 111)
        self.assertEqual(len(document["frames"]), 111)


def leap_frame(direction=(0.0, 0.0, -1.0)):
    """A Leap frame whose joints are easy to check by hand: finger f's joint j (mcp, pip, dip,
    tip = 0..3) at (10 f, 200 + j, -40 j) mm, except the middle finger's, at (0, 200, -40 j)."""
    pointables = []
    for f in range(5):
        joints = [[10.0 * f, 200.0 + j, -40.0 * j] for j in range(4)]
        if f == 2:
            joints = [[0.0, 200.0, -40.0 * j] for j in range(4)]
        pointables.append({"handId": 7, "type": f, "mcpPosition": joints[0],
                           "pipPosition": joints[1], "dipPosition": joints[2],
                           "tipPosition": joints[3]})
    hand = {"id": 7, "type": "right", "palmPosition": [0, 200, 20], "direction": list(direction),
            "confidence": 0.8}
    return {"timestamp": 1000, "hands": [hand], "pointables": pointables}


class LeapTest(TempDirTest):
    def test_joints_map_to_mano_order_in_metres(self):
        frame = leap_frame()
        k = leap.device_to_world(leap.hand_keypoints_mm(frame["hands"][0], frame["pointables"]),
                                 np.eye(4))
        # The wrist: the middle knuckle (0, 200, 0) mm minus the direction (0, 0, -1) times
        # 1.96 x |pip - mcp| = 1.96 x 40 mm = 78.4 mm: (0, 200, 78.4) mm.
        np.testing.assert_allclose(k[0], [0.0, 0.2, 0.0784], atol=1e-12)
        # index (type 1) mcp, pip, dip -> 1, 2, 3
        np.testing.assert_allclose(k[1:4], [[0.01, 0.2, 0.0], [0.01, 0.201, -0.04],
                                            [0.01, 0.202, -0.08]], atol=1e-12)
        np.testing.assert_allclose(k[4], [0.0, 0.2, 0.0], atol=1e-12)          # middle mcp
        np.testing.assert_allclose(k[7], [0.04, 0.2, 0.0], atol=1e-12)         # pinky mcp
        np.testing.assert_allclose(k[10], [0.03, 0.2, 0.0], atol=1e-12)        # ring mcp
        np.testing.assert_allclose(k[13:16], [[0.0, 0.2, 0.0], [0.0, 0.201, -0.04],
                                              [0.0, 0.202, -0.08]], atol=1e-12)  # thumb 1-3
        # tips: thumb, index, middle, ring, pinky
        np.testing.assert_allclose(k[16:], [[0.0, 0.203, -0.12], [0.01, 0.203, -0.12],
                                            [0.0, 0.2, -0.12], [0.03, 0.203, -0.12],
                                            [0.04, 0.203, -0.12]], atol=1e-12)

    def test_device_pose_maps_into_the_world(self):
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
        T[:3, 3] = [1.0, 2.0, 3.0]
        # (10, 0, 0) mm = (0.01, 0, 0) m, turned 90 degrees about z: (0, 0.01, 0), then moved.
        np.testing.assert_allclose(leap.device_to_world([[10.0, 0.0, 0.0]], T),
                                   [[1.0, 2.01, 3.0]], atol=1e-12)

    def test_a_hand_without_a_finger_is_a_clear_error(self):
        frame = leap_frame()
        del frame["pointables"][3]
        with self.assertRaisesRegex(_common.AdapterError, "ring"):
            leap.hand_keypoints_mm(frame["hands"][0], frame["pointables"])

    def test_the_loader_gives_every_recording_with_rigid_bones(self):
        for name in leap_data.NAMES:
            t_ns, keypoints = leap_data.load(name)
            self.assertEqual(keypoints.shape[1:], (21, 3), name)
            self.assertGreater(len(t_ns), 100, name)
            self.assertTrue(np.all(np.diff(t_ns) > 0), name)
            rate = 1e9 / np.median(np.diff(t_ns))
            self.assertTrue(100 < rate < 130, (name, rate))
            # Leap's fitted skeleton: the index proximal phalanx keeps its length (metres).
            bone = np.linalg.norm(keypoints[:, 2] - keypoints[:, 1], axis=1)
            self.assertLess(bone.std(), 1e-4, name)
            self.assertTrue(0.02 < bone.mean() < 0.06, (name, bone.mean()))

    def test_not_a_recording_is_a_clear_error(self):
        result = run_adapter("leap", self.file("x.json.lz", "not*base64"), "--endpoint",
                             "tcp://127.0.0.1:1")
        self.assertUserError(result, "neither JSON nor LZString")


class HamerTest(TempDirTest):
    def test_right_hand_rotmats_and_trans_go_out_as_given(self):
        sample = adapter_helpers.hamer_sample(3)
        hands = hamer.hands_of(sample, "sample")
        self.assertEqual(len(hands), 3)
        t_ns, hand = hands[1]
        self.assertIsNone(t_ns)
        self.assertEqual(hand["side"], "right")
        R = np.array(hand["rotmats"]).reshape(16, 3, 3)
        np.testing.assert_allclose(R[0], sample["global_orient"][1, 0])
        np.testing.assert_allclose(R[1:], sample["hand_pose"][1])
        # row-major: element 1 is R[0][1]
        self.assertEqual(hand["rotmats"][3][1], sample["hand_pose"][1, 2, 0, 1])
        self.assertEqual(hand["trans"], list(sample["pred_cam_t_full"][1]))
        self.assertEqual(hand["trans_origin"], "mano")

    def test_a_left_hand_is_mirrored_as_mano_mirrors_its_pose(self):
        rotvecs = np.random.default_rng(3).normal(0.0, 0.5, (16, 3))
        rotmats = Rotation.from_rotvec(rotvecs).as_matrix()
        hand = hamer.hamer_hand(rotmats, np.zeros(10), [0.1, 0.2, 0.5], is_right=False)
        self.assertEqual(hand["side"], "left")
        mirrored = Rotation.from_matrix(np.array(hand["rotmats"]).reshape(16, 3, 3)).as_rotvec()
        np.testing.assert_allclose(mirrored, rotvecs * [1, -1, -1], atol=1e-9)
        self.assertEqual(hand["trans"], [0.1, 0.2, 0.5])

    def test_axis_angle_instead_of_matrices_is_a_clear_error(self):
        sample = adapter_helpers.hamer_sample(2)
        sample["hand_pose"] = sample["hand_pose"] * 1.5
        with self.assertRaisesRegex(_common.AdapterError, "not a rotation matrix"):
            hamer.hands_of(sample, "sample")
        path = os.path.join(self.tmp, "bad.npz")
        np.savez(path, **{k: v for k, v in adapter_helpers.hamer_sample(2).items()
                          if k != "pred_cam_t_full"})
        self.assertUserError(run_adapter("hamer", path, "--endpoint", "tcp://127.0.0.1:1"),
                             "no `cam_t`")

    def test_a_bad_endpoint_is_a_clear_error(self):
        path = os.path.join(self.tmp, "hamer.npz")
        np.savez(path, **adapter_helpers.hamer_sample(2))
        self.assertUserError(run_adapter("hamer", path, "--rate", 30, "--endpoint", "localhost"),
                             "--endpoint localhost", "tcp://127.0.0.1:5555")

    def test_without_times_a_rate_is_needed(self):
        path = os.path.join(self.tmp, "hamer.npz")
        np.savez(path, **adapter_helpers.hamer_sample(2))
        self.assertUserError(run_adapter("hamer", path, "--endpoint", "tcp://127.0.0.1:1"),
                             "give --rate")


CSV_HEADER = ",".join(keypoints_csv.column_names(False))


def csv_row(t, offset=0.0, confidence=None):
    values = [t] + [0.01 * k + offset for k in range(63)]
    if confidence is not None:
        values += [confidence] * 21
    return ",".join("%r" % v for v in values)


class KeypointsCsvTest(TempDirTest):
    def test_rows_with_and_without_header_and_confidence(self):
        rows = keypoints_csv.parse_csv([CSV_HEADER, "# a comment", csv_row(0.5), "",
                                        csv_row(0.6)])
        self.assertEqual([r[0] for r in rows], [500000000, 600000000])
        np.testing.assert_allclose(rows[0][1][1], [0.03, 0.04, 0.05])
        self.assertIsNone(rows[0][2])
        rows = keypoints_csv.parse_csv([csv_row(1, confidence=0.25)])
        np.testing.assert_allclose(rows[0][2], [0.25] * 21)
        rows = keypoints_csv.parse_csv(["t_ns" + CSV_HEADER[1:], csv_row(7)])
        self.assertEqual(rows[0][0], 7)

    def test_errors_name_the_line_and_the_column(self):
        cases = [([csv_row(0).replace("0.01,", "abc,", 1)], "input:1, column y0"),
                 ([csv_row(0.5), csv_row(0.4)], "input:2: t does not increase"),
                 (["time" + CSV_HEADER[1:]], "must be `t`"),
                 ([csv_row(0), CSV_HEADER], "a header row after the data"),
                 ([csv_row(0).replace("0.01,", "nan,", 1)], "not finite")]
        for lines, fragment in cases:
            with self.assertRaises(_common.AdapterError) as raised:
                keypoints_csv.parse_csv(lines)
            self.assertIn(fragment, str(raised.exception))
        with self.assertRaisesRegex(_common.AdapterError, "input:1: 63 columns"):
            keypoints_csv.parse_csv([",".join(csv_row(0).split(",")[:63])])

    def test_units_order_and_the_millimetre_hint(self):
        path = self.file("k.csv", "\n".join([CSV_HEADER, csv_row(0.0, 10.0), csv_row(0.1, 10.0)]))
        args = keypoints_csv.build_parser().parse_args([path, "--endpoint", "x", "--units", "mm",
                                                        "--order", "mediapipe"])
        samples = keypoints_csv.read_samples(args)
        np.testing.assert_allclose(samples[1].hand["keypoints"][2], [0.01006, 0.01007, 0.01008])
        self.assertEqual(samples[1].hand["keypoint_order"], "mediapipe")
        self.assertEqual(samples[1].t_ns, 100000000)
        path = self.file("mm.csv", csv_row(0.0, 150.0))
        self.assertUserError(run_adapter("keypoints_csv", path, "--endpoint", "tcp://1.2.3.4:1"),
                             "millimetres", "--units mm")

    def test_json_form(self):
        frames = [{"t": 0.0, "keypoints": [[0.0, 0.0, 0.5]] * 21, "confidence": [1.0] * 21},
                  {"t": 0.1, "keypoints": [[0.0, 0.0, 0.5]] * 21}]
        rows = keypoints_csv.parse_json({"frames": frames})
        self.assertEqual([r[0] for r in rows], [0, 100000000])
        self.assertIsNone(rows[1][2])
        with self.assertRaisesRegex(_common.AdapterError, "some frames have times"):
            keypoints_csv.parse_json([frames[0], {"keypoints": frames[1]["keypoints"]}])


class ScheduleTest(unittest.TestCase):
    def test_input_timing_or_rate(self):
        S = _common.Sample
        samples = [S(0, 5_000_000_000, "/right", {}), S(0, 5_000_000_000, "/left", {}),
                   S(1, 5_020_000_000, "/right", {})]
        self.assertEqual(_common.schedule(samples, None),
                         [(0.0, 5_000_000_000), (0.0, 5_000_000_000), (0.02, 5_020_000_000)])
        # --rate paces by frame, the capture times stay the input's
        self.assertEqual(_common.schedule(samples, 10.0),
                         [(0.0, 5_000_000_000), (0.0, 5_000_000_000), (0.1, 5_020_000_000)])
        untimed = [S(0, None, "", {}), S(1, None, "", {})]
        self.assertEqual(_common.schedule(untimed, 4.0), [(0.0, 0), (0.25, 250_000_000)])
        with self.assertRaisesRegex(_common.AdapterError, "give --rate"):
            _common.schedule(untimed, None)


class ObjectPoseTest(TempDirTest):
    def test_rigid_transforms_pass_and_others_name_the_fix(self):
        T = np.eye(4)
        T[:3, :3] = Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix()
        T[:3, 3] = [0.1, 0.2, 0.3]
        np.testing.assert_array_equal(_common.check_rigid(T.ravel(), "p"), T)
        with self.assertRaisesRegex(_common.AdapterError, "transpose it"):
            _common.check_rigid(T.T, "p")
        with self.assertRaisesRegex(_common.AdapterError, "without scale"):
            _common.check_rigid(np.diag([2.0, 2.0, 2.0, 1.0]), "p")
        with self.assertRaisesRegex(_common.AdapterError, "shape 3x4"):
            _common.check_rigid(T[:3], "p")
        reflection = np.diag([-1.0, 1.0, 1.0, 1.0])
        with self.assertRaisesRegex(_common.AdapterError, "det R"):
            _common.check_rigid(reflection, "p")

    def test_folder_of_foundationpose_files_npy_and_json(self):
        folder = os.path.join(self.tmp, "ob_in_cam")
        os.mkdir(folder)
        poses = np.tile(np.eye(4), (3, 1, 1))
        poses[:, 2, 3] = [0.5, 0.6, 0.7]
        for i, T in enumerate(poses):
            np.savetxt(os.path.join(folder, "%06d.txt" % i), T)
        np.testing.assert_allclose(_common.read_object_poses(folder), poses)
        np.save(os.path.join(self.tmp, "poses.npy"), poses.reshape(3, 16))
        np.testing.assert_allclose(_common.read_object_poses(
            os.path.join(self.tmp, "poses.npy")), poses)
        path = self.file("poses.json", json.dumps({"poses": poses.tolist()}))
        np.testing.assert_allclose(_common.read_object_poses(path), poses)
        bad = self.file("bad.json", json.dumps([poses[0].T.tolist()]))
        with self.assertRaisesRegex(_common.AdapterError, "bad.json: pose 0: the last row"):
            _common.read_object_poses(bad)

    def test_pose_count_must_match_the_frames(self):
        hamer_path = os.path.join(self.tmp, "hamer.npz")
        np.savez(hamer_path, **adapter_helpers.hamer_sample(3))
        poses = adapter_helpers.object_poses_json(os.path.join(self.tmp, "p.json"), 2)
        self.assertUserError(run_adapter("hamer", hamer_path, "--endpoint", "tcp://127.0.0.1:1",
                                         "--rate", "30", "--object", "box", "--object-poses",
                                         poses), "2 object poses for 3 input frames")
        self.assertUserError(run_adapter("hamer", hamer_path, "--endpoint", "tcp://127.0.0.1:1",
                                         "--object", "box"), "go together")

    def test_meshes_ascii_and_binary_ply_and_obj(self):
        ascii_ply = adapter_helpers.write_box_ply(os.path.join(self.tmp, "box.ply"))
        v, f = _common.read_mesh(ascii_ply)
        np.testing.assert_allclose(v, adapter_helpers.BOX_VERTICES)
        np.testing.assert_array_equal(f, adapter_helpers.BOX_FACES)
        binary = os.path.join(self.tmp, "tri.ply")
        with open(binary, "wb") as out:
            out.write(b"ply\nformat binary_little_endian 1.0\nelement vertex 4\n"
                      b"property float x\nproperty float y\nproperty float z\n"
                      b"element face 1\nproperty list uchar int vertex_indices\nend_header\n")
            out.write(struct.pack("<12f", 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0))
            out.write(struct.pack("<B4i", 4, 0, 1, 2, 3))
        v, f = _common.read_mesh(binary)
        np.testing.assert_array_equal(f, [[0, 1, 2], [0, 2, 3]])  # the quad, fanned
        np.testing.assert_allclose(v[2], [1, 1, 0])
        obj = self.file("quad.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1 2/2 3/3 -1\n")
        np.testing.assert_array_equal(_common.read_mesh(obj)[1], [[0, 1, 2], [0, 2, 3]])
        with self.assertRaisesRegex(_common.AdapterError, "outside the 4 vertices"):
            _common.read_mesh(self.file("bad.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 5\n"))


class MediaPipeTest(TempDirTest):
    def test_translation_from_image_landmarks_is_recovered(self):
        rng = np.random.default_rng(5)
        world = rng.normal(0.0, 0.04, (21, 3))
        t = np.array([0.05, -0.03, 0.6])
        fx, fy, cx, cy, w, h = 600.0, 610.0, 320.0, 240.0, 640.0, 480.0
        camera = world + t
        image = np.stack([(fx * camera[:, 0] / camera[:, 2] + cx) / w,
                          (fy * camera[:, 1] / camera[:, 2] + cy) / h, np.zeros(21)], axis=1)
        np.testing.assert_allclose(mediapipe.translation_from_image(
            world, image, (fx, fy, cx, cy), (w, h)), t, atol=1e-9)

    def result_json(self, world, image=None):
        frames = [{"timestamp_ms": 33.0 * i,
                   "handedness": [[{"category_name": "Left", "score": 0.9}]],
                   "hand_world_landmarks": [[{"x": p[0], "y": p[1], "z": p[2]} for p in world]]}
                  for i in range(2)]
        if image is not None:
            for f in frames:
                f["hand_landmarks"] = [image.tolist()]
        return self.file("mp.json", json.dumps(frames))

    def test_wrist_position_result_fields_and_handedness(self):
        world = np.random.default_rng(2).normal(0.0, 0.04, (21, 3))
        path = self.result_json(world)
        args = mediapipe.build_parser().parse_args([path, "--endpoint", "x", "--wrist-position",
                                                    "0.1", "0.2", "0.5"])
        samples = mediapipe.read_samples(args)
        self.assertEqual([s.t_ns for s in samples], [0, 33000000])
        hand = samples[1].hand
        np.testing.assert_allclose(hand["keypoints"][0], [0.1, 0.2, 0.5])
        np.testing.assert_allclose(hand["keypoints"] - hand["keypoints"][0], world - world[0])
        self.assertEqual((hand["side"], samples[1].stream), ("left", "/left"))
        self.assertEqual(hand["keypoint_order"], "mediapipe")
        np.testing.assert_allclose(hand["confidence"], [0.9] * 21)
        args.swap_handedness = True
        self.assertEqual(mediapipe.read_samples(args)[0].hand["side"], "right")

    def test_placement_must_be_chosen(self):
        path = self.result_json(np.zeros((21, 3)))
        self.assertUserError(run_adapter("mediapipe", path, "--endpoint", "tcp://127.0.0.1:1"),
                             "--wrist-position", "--intrinsics")
        self.assertUserError(run_adapter("mediapipe", path, "--endpoint", "tcp://127.0.0.1:1",
                                         "--intrinsics", 600, 600, 320, 240, "--image-size",
                                         640, 480), "no image landmarks")


class DatasetTest(TempDirTest):
    def capture(self, n=6, **extra):
        poses = [adapter_helpers.hand_pose(t) for t in range(n)]
        T = np.tile(np.eye(4), (n, 1, 1))
        T[:, 0, 3] = 0.001 * np.arange(n)
        path = os.path.join(self.tmp, "capture.npz")
        np.savez(path, fullpose=np.stack([p for p, _ in poses]), shape=np.zeros(10),
                 transl=np.stack([t for _, t in poses]), obj_T=T, fps=30.0, **extra)
        return path, poses, T

    def test_a_capture_becomes_a_recording_with_its_mesh(self):
        path, poses, T = self.capture()
        mesh = adapter_helpers.write_box_ply(os.path.join(self.tmp, "box.ply"))
        out = os.path.join(self.tmp, "out", "mine.tochrec")
        os.mkdir(os.path.dirname(out))
        result = run_adapter("dataset", path, "--out", out, "--object-mesh", mesh)
        self.assertEqual(result.returncode, 0, result.stderr)
        header, clean, noisy = loopback.read_recording(out)
        self.assertEqual((header["fps"], header["object_id"], header["object_mesh"],
                          header["object_nv"], header["object_nf"], header["noise_set"]),
                         (30.0, "box", "mine.ply", 8, 12, "capture"))
        self.assertEqual(clean, noisy)
        self.assertEqual([f["seq"] for f in clean], list(range(6)))
        self.assertEqual(clean[3]["t_ns"], 100000000)
        np.testing.assert_allclose(clean[4]["hand"]["pose"], poses[4][0])
        np.testing.assert_allclose(clean[4]["hand"]["trans"], poses[4][1])
        np.testing.assert_allclose(np.reshape(clean[5]["obj"]["T"], (4, 4)), T[5])
        self.assertTrue(os.path.isfile(os.path.join(self.tmp, "out", "mine.ply")))

    def test_noise_goes_on_the_noisy_stream_only(self):
        path, poses, _ = self.capture()
        out = os.path.join(self.tmp, "noisy.tochrec")
        result = run_adapter("dataset", path, "--out", out, "--object-mesh",
                             adapter_helpers.write_box_ply(os.path.join(self.tmp, "box.ply")),
                             "--noise-trans-m", 0.01, "--seed", 4)
        self.assertEqual(result.returncode, 0, result.stderr)
        header, clean, noisy = loopback.read_recording(out)
        self.assertEqual(header["noise_set"], "gaussian")
        offsets = np.array([np.subtract(n["hand"]["trans"], c["hand"]["trans"])
                            for c, n in zip(clean, noisy)])
        self.assertTrue(0.002 < np.abs(offsets).mean() < 0.02, offsets)
        self.assertEqual(clean[2]["hand"]["pose"], noisy[2]["hand"]["pose"])

    def test_a_grab_like_npz_of_nested_maps(self):
        n = 5
        rng = np.random.default_rng(8)
        fullpose, orient = rng.normal(0, 0.2, (n, 45)), rng.normal(0, 0.2, (n, 3))
        obj_rot, obj_transl = rng.normal(0, 0.5, (n, 3)), rng.normal(0, 0.1, (n, 3))
        adapter_helpers.write_box_ply(os.path.join(self.tmp, "box.ply"))
        path = os.path.join(self.tmp, "s1_box.npz")
        np.savez(path, framerate=120.0,
                 rhand={"params": {"fullpose": fullpose, "global_orient": orient,
                                   "transl": np.zeros((n, 3)), "hand_pose": np.zeros((n, 24))}},
                 object={"params": {"global_orient": obj_rot, "transl": obj_transl},
                         "object_mesh": "box.ply"})
        out = os.path.join(self.tmp, "grab.tochrec")
        result = run_adapter("dataset", path, "--out", out, "--prefix", "rhand.params",
                             "--object-prefix", "object")
        self.assertEqual(result.returncode, 0, result.stderr)
        header, clean, _ = loopback.read_recording(out)
        self.assertEqual((header["fps"], header["object_id"], len(clean)), (120.0, "box", n))
        np.testing.assert_allclose(clean[3]["hand"]["pose"][:3], orient[3])
        np.testing.assert_allclose(clean[3]["hand"]["pose"][3:], fullpose[3])
        T = np.reshape(clean[4]["obj"]["T"], (4, 4))
        np.testing.assert_allclose(T[:3, :3], Rotation.from_rotvec(obj_rot[4]).as_matrix(),
                                   atol=1e-12)
        np.testing.assert_allclose(T[:3, 3], obj_transl[4])

    def test_an_arctic_like_npy_map_with_object_poses_from_a_file(self):
        n = 4
        path = os.path.join(self.tmp, "seq.mano.npy")
        np.save(path, {"right": {"rot": np.zeros((n, 3)), "pose": np.full((n, 45), 0.1),
                                 "trans": np.ones((n, 3)), "shape": np.zeros(10)},
                       "left": {"rot": np.zeros((n, 3)), "pose": np.zeros((n, 45)),
                                "trans": np.zeros((n, 3)), "shape": np.zeros(10)}})
        poses = adapter_helpers.object_poses_json(os.path.join(self.tmp, "p.json"), n)
        mesh = adapter_helpers.write_box_ply(os.path.join(self.tmp, "box.ply"))
        out = os.path.join(self.tmp, "arctic.tochrec")
        common = [path, "--out", out, "--fps", 30, "--object-mesh", mesh]
        self.assertUserError(run_adapter("dataset", *common, "--object-poses", poses),
                             "ambiguous", "--prefix")
        result = run_adapter("dataset", *common, "--prefix", "right", "--object-poses", poses)
        self.assertEqual(result.returncode, 0, result.stderr)
        _, clean, _ = loopback.read_recording(out)
        self.assertEqual(clean[2]["hand"]["pose"], [0.0] * 3 + [0.1] * 45)
        self.assertEqual(clean[2]["hand"]["trans"], [1.0, 1.0, 1.0])
        short = adapter_helpers.object_poses_json(os.path.join(self.tmp, "short.json"), n - 1)
        self.assertUserError(run_adapter("dataset", *common, "--prefix", "right",
                                         "--object-poses", short), "3 object poses for 4 frames")

    def test_keys_by_alias_at_any_depth_and_clear_errors(self):
        tree = {"rhand": {"params": {"hand_pose": np.zeros((4, 45)), "global_orient":
                                     np.zeros((4, 3)), "transl": np.zeros((4, 3))}},
                "lhand": {"params": {"transl": np.zeros((4, 3))}},
                "object": {"obj_rot": np.zeros((4, 3)), "obj_trans": np.ones((4, 3))}}
        path = os.path.join(self.tmp, "grab.pkl")
        with open(path, "wb") as out:
            pickle.dump(tree, out)
        args = dataset.build_parser().parse_args([path, "--out", "x", "--fps", "60",
                                                  "--object-mesh", "box.ply"])
        with self.assertRaisesRegex(_common.AdapterError, "ambiguous .*--prefix"):
            dataset.read_capture(args)
        args.prefix = "rhand"
        with self.assertRaisesRegex(_common.AdapterError, "no object poses"):
            dataset.read_capture(args)
        capture = dataset.Capture(path)
        np.testing.assert_allclose(dataset.object_poses(capture, 4)[2][:3, 3], [1, 1, 1])
        bad, _, _ = self.capture(n=3)
        np.savez(bad, pose=np.zeros((3, 47)), trans=np.zeros((3, 3)))
        self.assertUserError(run_adapter("dataset", bad, "--out", os.path.join(self.tmp, "o.r")),
                             "`pose` has shape (3, 47)")


if __name__ == "__main__":
    unittest.main()
