#!/usr/bin/python3
"""Imports a captured hand-object sequence (MANO parameters and object poses) as a `.tochrec`
recording, so that `toch eval --recordings` scores toch on it and `toch replay` plays it.

    /usr/bin/python3 clients/adapters/dataset.py capture.npz --out my/capture.tochrec \\
        [--object-mesh mug.ply] [--fps 30] [--noise-trans-m 0.01 --noise-pose-rad 0.05]

INPUT is a .npz, a .npy holding a map (np.save of a dict), or a .pkl: nested maps of arrays, as
GRAB's, ARCTIC's and TACO's per-sequence exports are. (.npy and .pkl files, and maps inside a
.npz, are unpickled, which can run code: import only files you trust.) A key is looked up by its
name at any depth (`rhand.params.transl` is found as `transl`); when a name occurs more than
once, choose the hand's subtree with `--prefix` (`--prefix rhand`) and the object's with
`--object-prefix` (`--object-prefix object`), where `global_orient` and `transl` also name the
object's pose. Keys, each with its accepted aliases, N being the number of frames:

  pose          (N, 48) MANO's 16 joints, axis-angle, rad      aliases: fullpose
     or         hand_pose (N, 45) with global_orient (N, 3)      aliases: root_orient, rot; a
                                                                 `pose`/`fullpose` of (N, 45)
  betas         (10,) or (N, 10) MANO's shape                    aliases: shape
  trans         (N, 3) MANO's translation, m, world frame        aliases: transl
  obj_T         (N, 4, 4) T_world_object, row-major, m           aliases: object_T, T_world_object,
                                                                          obj_pose
     or         obj_rot (N, 3) axis-angle with obj_trans (N, 3)  aliases: object_rot,
                                                                          object_trans, obj_transl
     or         --object-poses FILE (the adapters' pose files: a folder of 4x4 .txt/.npy, an
                (N, 4, 4) .npy, a .json list)
  object_mesh   the mesh's path (PLY/OBJ), relative to INPUT's folder   aliases: obj_mesh,
                                                                          mesh_path
  object_id     the object's id (default: the mesh file's stem)   aliases: obj_name
  fps           frames per second                                aliases: framerate
  side          "right" or "left" (default right)                aliases: is_right (1/0)
  pose_space    "flat" (default) or "mean" (MANO's flat_hand_mean=False; docs/PROTOCOL.md)
  trans_origin  "mano" (default) or "wrist"

Options override the file's `object_mesh`, `object_id`, `fps`, `side` and `pose_space`. The
parameters describe a hand of the hand model toch poses with (`--hand` of toch eval and toch
refine: a model imported from MANO for a MANO capture).

Output: the recording (docs/RECORDING.md), whose `clean` stream is the capture and whose `noisy`
stream is the same, unless noise is asked: Gaussian noise of `--noise-trans-m` (m, per axis) on
`trans` and `--noise-pose-rad` (rad, per component) on `pose`, drawn from `--seed`. The mesh is
written beside it as `<name>.ply` (the header names it), so that the recording can be moved with
its mesh. The noise set in the header is `--noise-set` (default `capture`, or `gaussian` with
noise): `toch eval` groups recordings by it.
"""

import argparse
import os
import pickle
import struct
import sys
import zlib

import numpy as np
from scipy.spatial.transform import Rotation

import _common
from _common import AdapterError
from toch_client import frame_message

import msgpack

MAGIC = b"TOCHREC\n"
MAX_RECORD_BYTES = 16 << 20
KEYS = {
    "pose": ("pose", "fullpose"),
    "hand_pose": ("hand_pose",),
    "global_orient": ("global_orient", "root_orient", "rot"),
    "betas": ("betas", "shape"),
    "trans": ("trans", "transl"),
    "obj_T": ("obj_T", "object_T", "T_world_object", "obj_pose"),
    "obj_rot": ("obj_rot", "object_rot"),
    "obj_trans": ("obj_trans", "object_trans", "obj_transl"),
    "object_mesh": ("object_mesh", "obj_mesh", "mesh_path"),
    "object_id": ("object_id", "obj_name"),
    "fps": ("fps", "framerate"),
    "side": ("side",),
    "is_right": ("is_right",),
    "pose_space": ("pose_space",),
    "trans_origin": ("trans_origin",),
}


def flatten(tree, prefix=""):
    """{dotted path: leaf} of nested maps (objects with `__dict__` count as maps)."""
    out = {}
    items = tree.items() if isinstance(tree, dict) else vars(tree).items()
    for key, value in items:
        path = prefix + str(key)
        if isinstance(value, dict) or (hasattr(value, "__dict__") and
                                       not isinstance(value, np.ndarray)):
            out.update(flatten(value, path + "."))
        else:
            out[path] = value
    return out


def _unwrap(value):
    """A 0-d object array (a map that np.save pickled) as its content."""
    if isinstance(value, np.ndarray) and value.dtype == object and value.ndim == 0:
        return value.item()
    return value


class Capture:
    """The leaves of an input file (or of one subtree), looked up by name and alias."""

    def __init__(self, path, leaves=None):
        self.path = path
        if leaves is not None:
            self.leaves = leaves
            return
        try:
            if path.endswith(".npz"):
                with np.load(path, allow_pickle=True) as data:
                    tree = {k: _unwrap(data[k]) for k in data.files}
            elif path.endswith(".npy"):
                tree = _unwrap(np.load(path, allow_pickle=True))
            elif path.endswith(".pkl"):
                with open(path, "rb") as stream:
                    tree = pickle.load(stream, encoding="latin1")
            elif not os.path.isfile(path):
                raise AdapterError("%s: no such file" % path)
            else:
                raise AdapterError("%s: give the capture as .npz, .npy or .pkl" % path)
        except (ValueError, OSError, pickle.UnpicklingError, EOFError, ImportError) as e:
            raise AdapterError("%s: cannot read it (%s)" % (path, e))
        if not isinstance(tree, dict):
            raise AdapterError("%s: the file holds a %s; give a map of arrays"
                               % (path, type(tree).__name__))
        self.leaves = flatten(tree)

    def subtree(self, prefix, option):
        """The leaves under `prefix` (dotted), or all of them for None."""
        if not prefix:
            return self
        leaves = {k[len(prefix) + 1:]: v for k, v in self.leaves.items()
                  if k.startswith(prefix + ".")}
        if not leaves:
            raise AdapterError("%s: nothing under %s %s (top-level keys: %s)" % (
                self.path, option, prefix, ", ".join(sorted({k.split(".")[0]
                                                             for k in self.leaves}))))
        return Capture(self.path, leaves)

    def get(self, key):
        """The leaf for `key` or one of its aliases, or None; AdapterError when ambiguous."""
        found = [k for k in self.leaves for name in KEYS[key]
                 if k == name or k.endswith("." + name)]
        if len(found) > 1:
            raise AdapterError("%s: `%s` is ambiguous (%s): choose the subtree with --prefix"
                               % (self.path, key, ", ".join(sorted(found))))
        return self.leaves[found[0]] if found else None

    def array(self, key, shape, n=None):
        """The leaf `key` as a float array of `shape` (None: N), or None when absent."""
        value = self.get(key)
        if value is None:
            return None
        try:
            value = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise AdapterError("%s: `%s` is not an array of numbers" % (self.path, key))
        if len(shape) == 2 and shape[1] == 3 and value.shape[1:] == (1, 3):
            value = value.reshape(-1, 3)
        expected = tuple(n if s is None else s for s in shape)
        if value.shape != expected and not (n is None and value.shape[1:] == expected[1:]):
            raise AdapterError("%s: `%s` has shape %s; expected %s (N = frames)"
                               % (self.path, key, value.shape,
                                  "(%s)" % ", ".join("N" if s is None else str(s)
                                                     for s in shape)))
        if not np.all(np.isfinite(value)):
            raise AdapterError("%s: `%s` holds NaN or Inf" % (self.path, key))
        return value

    def text(self, key):
        value = self.get(key)
        if value is None:
            return None
        value = np.asarray(value).ravel()
        return str(value[0]) if value.size == 1 else None


def object_poses(capture, n, own_subtree=False):
    """T_world_object (n, 4, 4) from obj_T, or obj_rot + obj_trans; in the object's own subtree
    (`own_subtree`), also from its `global_orient` + `transl` (GRAB's object parameters)."""
    T = capture.get("obj_T")
    if T is not None:
        T = np.asarray(T, dtype=float)
        if T.shape == (n, 16):
            T = T.reshape(n, 4, 4)
        if T.shape != (n, 4, 4):
            raise AdapterError("%s: `obj_T` has shape %s; expected (%d, 4, 4)"
                               % (capture.path, T.shape, n))
    else:
        rot, trans = capture.array("obj_rot", (n, 3)), capture.array("obj_trans", (n, 3))
        if own_subtree and rot is None and trans is None:
            rot, trans = capture.array("global_orient", (n, 3)), capture.array("trans", (n, 3))
        if rot is None or trans is None:
            raise AdapterError("%s: no object poses: give `obj_T` (N, 4, 4), or `obj_rot` and "
                               "`obj_trans` (N, 3), or --object-poses FILE" % capture.path)
        T = np.tile(np.eye(4), (n, 1, 1))
        T[:, :3, :3] = Rotation.from_rotvec(rot).as_matrix()
        T[:, :3, 3] = trans
    return np.stack([_common.check_rigid(T[i], "%s: obj_T[%d]" % (capture.path, i))
                     for i in range(n)])


def read_capture(args):
    """(frames' hands, T_world_object per frame, fps, object id, mesh path) from INPUT."""
    whole = Capture(args.input)
    capture = whole.subtree(args.prefix, "--prefix")
    pose = capture.get("pose")
    if pose is not None and np.shape(pose)[1:] == (45,):
        pose = None  # the 15 finger joints alone (GRAB's `fullpose`): with global_orient
        hand_pose = capture.array("pose", (None, 45))
    else:
        pose = capture.array("pose", (None, 48))
        hand_pose = capture.array("hand_pose", (None, 45)) if pose is None else None
    if pose is None:
        orient = capture.array("global_orient", (None, 3))
        if hand_pose is None or orient is None:
            raise AdapterError("%s: no MANO pose: give `pose` (N, 48), or `hand_pose` (N, 45) "
                               "with `global_orient` (N, 3); keys found: %s"
                               % (args.input, ", ".join(sorted(capture.leaves))))
        if len(hand_pose) != len(orient):
            raise AdapterError("%s: %d hand_pose rows, %d global_orient rows"
                               % (args.input, len(hand_pose), len(orient)))
        pose = np.concatenate([orient, hand_pose], axis=1)
    n = len(pose)
    if n == 0:
        raise AdapterError("%s: the capture has no frames" % args.input)
    trans = capture.array("trans", (n, 3))
    if trans is None:
        raise AdapterError("%s: no `trans` (N, 3), MANO's translation" % args.input)
    betas = capture.array("betas", (10,))
    if betas is None:
        betas = np.zeros(10)
    betas = np.broadcast_to(betas, (n, 10)) if betas.shape == (10,) else betas
    if betas.shape != (n, 10):
        raise AdapterError("%s: `betas` must be (10,) or (%d, 10)" % (args.input, n))
    if args.object_poses is not None:
        T = _common.read_object_poses(args.object_poses)
        if len(T) != n:
            raise AdapterError("%s: %d object poses for %d frames: give one pose per frame"
                               % (args.object_poses, len(T), n))
    elif args.object_prefix:
        T = object_poses(whole.subtree(args.object_prefix, "--object-prefix"), n, True)
    else:
        T = object_poses(capture, n)

    def meta(key):
        """A text leaf of the sequence: in the object's subtree, the hand's, then anywhere."""
        trees = [capture, whole]
        if args.object_prefix:
            trees.insert(0, whole.subtree(args.object_prefix, "--object-prefix"))
        for tree in trees:
            value = tree.text(key)
            if value is not None:
                return value
        return None

    fps = args.fps if args.fps is not None else meta("fps")
    if fps is None:
        raise AdapterError("%s: no `fps`: give --fps" % args.input)
    fps = float(fps)
    if not fps > 0:
        raise AdapterError("fps %g: give a rate above 0" % fps)
    side = args.side or capture.text("side")
    if side is None:
        is_right = capture.text("is_right")
        side = "right" if is_right is None or float(is_right) > 0.5 else "left"
    if side not in ("right", "left"):
        raise AdapterError("side %r: give right or left" % side)
    pose_space = args.pose_space or capture.text("pose_space") or "flat"
    trans_origin = capture.text("trans_origin") or "mano"
    for name, value, choices in (("pose_space", pose_space, ("flat", "mean")),
                                 ("trans_origin", trans_origin, ("mano", "wrist"))):
        if value not in choices:
            raise AdapterError("%s %r: give one of %s" % (name, value, ", ".join(choices)))

    mesh = args.object_mesh
    if mesh is None:
        mesh = meta("object_mesh")
        if mesh is None:
            raise AdapterError("%s: no `object_mesh`: give --object-mesh FILE" % args.input)
        mesh = os.path.join(os.path.dirname(os.path.abspath(args.input)), mesh)
    object_id = args.object or meta("object_id") or \
        os.path.splitext(os.path.basename(mesh))[0]
    hands = [{"side": side, "pose": pose[i], "betas": betas[i], "trans": trans[i],
              "pose_space": pose_space, "trans_origin": trans_origin} for i in range(n)]
    return hands, T, fps, object_id, mesh


def add_noise(hands, trans_sigma, pose_sigma, seed):
    """The hands with Gaussian noise on trans (m) and pose (rad), from `seed`."""
    rng = np.random.default_rng(seed)
    out = []
    for hand in hands:
        noisy = dict(hand)
        noisy["trans"] = np.asarray(hand["trans"]) + rng.normal(0.0, trans_sigma, 3)
        noisy["pose"] = np.asarray(hand["pose"]) + rng.normal(0.0, pose_sigma, 48)
        out.append(noisy)
    return out


def _record(kind, payload):
    data = msgpack.packb(payload, use_bin_type=True)
    if len(data) > MAX_RECORD_BYTES:
        raise AdapterError("a record of %d bytes is over the format's 16 MiB" % len(data))
    return struct.pack("<IcI", len(data), kind, zlib.crc32(data)) + data


def write_recording(path, header, clean, noisy):
    """Writes a .tochrec (docs/RECORDING.md): the header, then each instant's clean and noisy
    frame payloads."""
    with open(path, "wb") as out:
        out.write(MAGIC)
        out.write(_record(b"H", header))
        for c, n in zip(clean, noisy):
            out.write(_record(b"C", c))
            out.write(_record(b"N", n))


def write_ply(path, vertices, faces):
    """An ASCII PLY of the mesh, vertices and faces in their order."""
    with open(path, "w") as out:
        out.write("ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
                  "property float z\nelement face %d\nproperty list uchar int vertex_indices\n"
                  "end_header\n" % (len(vertices), len(faces)))
        for v in np.asarray(vertices, dtype=np.float32):
            out.write("%.9g %.9g %.9g\n" % tuple(v))
        for f in faces:
            out.write("3 %d %d %d\n" % tuple(f))


def run(args):
    hands, T, fps, object_id, mesh_path = read_capture(args)
    vertices, faces = _common.read_mesh(mesh_path)
    noisy_hands = hands
    noise_set = args.noise_set
    if args.noise_trans_m > 0 or args.noise_pose_rad > 0:
        noisy_hands = add_noise(hands, args.noise_trans_m, args.noise_pose_rad, args.seed)
        noise_set = noise_set or "gaussian"
    noise_set = noise_set or "capture"
    out_dir = os.path.dirname(os.path.abspath(args.out))
    mesh_name = os.path.splitext(os.path.basename(args.out))[0] + ".ply"
    if not os.path.isdir(out_dir):
        raise AdapterError("--out %s: the folder %s does not exist" % (args.out, out_dir))
    stream = args.stream or os.path.splitext(os.path.basename(args.out))[0]

    def frames(hand_list):
        return [frame_message(stream, i, int(round(i * 1e9 / fps)), hand, object_id, T=T[i])
                for i, hand in enumerate(hand_list)]

    header = {"v": 1, "fps": fps, "seed": int(args.seed), "split": "", "noise_set": noise_set,
              "object_id": object_id, "object_mesh": mesh_name, "object_nv": len(vertices),
              "object_nf": len(faces), "source": "dataset.py: " + os.path.basename(args.input),
              "grasp": "", "phase_starts": []}
    write_ply(os.path.join(out_dir, mesh_name), vertices, faces)
    write_recording(args.out, header, frames(hands), frames(noisy_hands))
    sys.stdout.write("dataset.py: wrote %d frames (%s) to %s, the mesh to %s\n"
                     % (len(hands), noise_set, args.out, os.path.join(out_dir, mesh_name)))


def build_parser():
    head, _, body = __doc__.strip().partition("\n\n")
    p = argparse.ArgumentParser(prog="dataset.py", description=head, epilog=body,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="INPUT", help="the capture, .npz or .pkl")
    p.add_argument("--out", required=True, metavar="FILE.tochrec", help="the recording to write")
    p.add_argument("--prefix", metavar="KEY", help="look the hand's keys up under this subtree "
                   "only (e.g. rhand)")
    p.add_argument("--object-prefix", metavar="KEY",
                   help="look the object's pose up under this subtree (e.g. object), where "
                        "`global_orient` and `transl` also name it")
    p.add_argument("--object-poses", metavar="FILE",
                   help="the object's poses from this file instead (the adapters' formats: a "
                        "folder of 4x4 .txt/.npy, an (N, 4, 4) .npy, a .json list)")
    p.add_argument("--object-mesh", metavar="FILE", help="the object's mesh (PLY/OBJ, metres)")
    p.add_argument("--object", metavar="ID", help="the object's id")
    p.add_argument("--fps", type=float, help="frames per second")
    p.add_argument("--side", choices=("right", "left"), help="the hand's side")
    p.add_argument("--pose-space", choices=("flat", "mean"), help="the pose's space")
    p.add_argument("--stream", metavar="ID", help="the frames' stream id (default: the name)")
    p.add_argument("--noise-trans-m", type=float, default=0.0, metavar="M",
                   help="Gaussian noise on the noisy stream's trans, m (default 0)")
    p.add_argument("--noise-pose-rad", type=float, default=0.0, metavar="RAD",
                   help="Gaussian noise on the noisy stream's pose, rad (default 0)")
    p.add_argument("--noise-set", metavar="NAME", help="the header's noise set")
    p.add_argument("--seed", type=int, default=0, help="the noise's seed (default 0)")
    return p


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        if args.noise_trans_m < 0 or args.noise_pose_rad < 0:
            raise AdapterError("noise sigmas must be >= 0")
        if args.seed < 0:
            raise AdapterError("--seed must be >= 0")
        run(args)
    except AdapterError as e:
        sys.stderr.write("dataset.py: error: %s\n" % e)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
