#!/usr/bin/python3
"""Publishes HaMeR's hand reconstructions to `toch refine` as MANO rotation matrices.

Input: HaMeR's MANO output, as NumPy .npz or JSON (the same keys in both):

  global_orient   (..., 1, 3, 3) or (..., 3, 3)  the wrist's rotation matrix (camera frame)
  hand_pose       (..., 15, 3, 3)                the 15 finger joints' rotation matrices, MANO's
                                                  order (index, middle, pinky, ring, thumb; 3 each)
  betas           (..., 10) or (10,)             MANO's shape
  cam_t           (..., 3)                       the camera translation, metres; aliases
                                                  `pred_cam_t_full`, `cam_t_full`
  is_right        (...,) or a scalar             1 right hand, 0 left; alias `right`; default 1
  t_ns            (...,), optional               capture times, ns (else give --rate)

(`rotmats` (..., 16, 3, 3) may replace `global_orient` + `hand_pose`.) INPUT is one file, whose
first axis is the frame (one hand per frame), or a folder of per-frame files (name order), whose
first axis, if any, is the hands seen in that frame.

What is sent: `rotmats` (16 row-major 3x3, global orientation first), `betas`, and `trans` = cam_t
with `trans_origin: "mano"`. HaMeR's MANO layer poses the hand with no translation, so its
vertices sit where MANO puts them (the wrist at J_0(betas), about 9 cm from the origin), and it
adds `cam_t` to them to place the hand in the camera frame (OpenCV's axes: x right, y down, z
forward, as its projection uses): that is MANO's own `trans`. Give HaMeR's `pred_cam_t_full` (the
demo's translation in the full image), not the crop's weak-perspective `pred_cam`. The world
frame of the frames is then the camera frame. This is exact when toch refine poses hands with a
model imported from MANO (`--hand`, docs/HAND_MODEL.md); with the embedded default hand (J_0 = 0)
the hand lands J_0(betas) away from HaMeR's.

Left hands: HaMeR reconstructs a left hand as a right hand in the mirrored image. Each rotation
is mirrored back, R -> M R M with M = diag(-1, 1, 1) (axis-angle (x, y, z) -> (x, -y, -z), MANO's
left-right mirror), and sent with `side: "left"`; `pred_cam_t_full` is already that of the
unmirrored image and goes out as it is. The stream is `ID/right` or `ID/left`.
"""

import os
import sys

import numpy as np

import _common
from _common import AdapterError, Sample

ROTATION_TOLERANCE = 1e-3   # docs/PROTOCOL.md's test of hand.rotmats
MIRROR = np.diag([-1.0, 1.0, 1.0])
ALIASES = {"cam_t": ("cam_t", "pred_cam_t_full", "cam_t_full"), "is_right": ("is_right", "right")}


def _get(data, key, where, required=True):
    for name in ALIASES.get(key, (key,)):
        if name in data:
            return np.asarray(data[name], dtype=float)
    if required:
        raise AdapterError("%s: no `%s` (keys: %s); HaMeR's output needs global_orient, "
                           "hand_pose, betas and cam_t" % (where, key, ", ".join(sorted(data))))
    return None


def rotation_matrices(data, where):
    """The (H, 16, 3, 3) joint rotations of the H hands in `data`, checked."""
    rotmats = _get(data, "rotmats", where, required=False)
    if rotmats is None:
        orient = _get(data, "global_orient", where)
        pose = _get(data, "hand_pose", where)
        orient = orient.reshape(-1, 1, 3, 3) if orient.size % 9 == 0 else orient
        pose = pose.reshape(-1, 15, 3, 3) if pose.size % 135 == 0 else pose
        if orient.ndim != 4 or pose.ndim != 4 or len(orient) != len(pose):
            raise AdapterError("%s: global_orient must be (N, 1, 3, 3) and hand_pose (N, 15, 3, "
                               "3) with the same N (HaMeR's rotation matrices, not axis-angle)"
                               % where)
        rotmats = np.concatenate([orient, pose], axis=1)
    elif rotmats.size % 144 == 0:
        rotmats = rotmats.reshape(-1, 16, 3, 3)
    else:
        raise AdapterError("%s: rotmats must be (N, 16, 3, 3)" % where)
    if not np.all(np.isfinite(rotmats)):
        raise AdapterError("%s: a rotation matrix holds NaN or Inf" % where)
    error = np.abs(np.swapaxes(rotmats, -1, -2) @ rotmats - np.eye(3)).max(axis=(-1, -2))
    bad = np.argwhere((error > ROTATION_TOLERANCE) | (np.linalg.det(rotmats) <= 0))
    if len(bad):
        hand, joint = bad[0]
        raise AdapterError("%s: hand %d, joint %d is not a rotation matrix (R^T R - I up to %.3g, "
                           "det %.3g): give HaMeR's rotation matrices (pose2rot=False), not "
                           "axis-angle or 6D" % (where, hand, joint, error[hand, joint],
                                                 np.linalg.det(rotmats[hand, joint])))
    return rotmats


def hamer_hand(rotmats, betas, cam_t, is_right):
    """The protocol hand of one HaMeR hand: rotmats (16, 3, 3), betas (10,), cam_t (3,) =
    pred_cam_t_full, is_right. A left hand's rotations are mirrored (M R M)."""
    rotmats = np.asarray(rotmats, dtype=float)
    if not is_right:
        rotmats = MIRROR @ rotmats @ MIRROR
    return {"side": "right" if is_right else "left",
            "rotmats": rotmats.reshape(16, 9).tolist(),
            "betas": [float(b) for b in betas],
            "trans": [float(x) for x in cam_t],
            "trans_origin": "mano"}


def hands_of(data, where):
    """[(t_ns or None, hand)] for every hand in one loaded file."""
    rotmats = rotation_matrices(data, where)
    n = len(rotmats)
    betas = _get(data, "betas", where)
    betas = np.broadcast_to(betas, (n, 10)) if betas.shape[-1:] == (10,) else betas
    cam_t = _get(data, "cam_t", where).reshape(-1, 3)
    is_right = _get(data, "is_right", where, required=False)
    is_right = np.ones(n) if is_right is None else np.broadcast_to(is_right.ravel(), (n,))
    t_ns = _get(data, "t_ns", where, required=False)
    for name, array in (("betas", betas), ("cam_t", cam_t)):
        if len(array) != n:
            raise AdapterError("%s: %d rows of %s for %d hands: give one per hand"
                               % (where, len(array), name, n))
    if betas.shape != (n, 10):
        raise AdapterError("%s: betas must be (N, 10), MANO's 10 shape coefficients" % where)
    if t_ns is not None and t_ns.size != n:
        raise AdapterError("%s: %d t_ns for %d hands" % (where, t_ns.size, n))
    times = [None] * n if t_ns is None else [int(t) for t in t_ns.ravel()]
    return [(times[i], hamer_hand(rotmats[i], betas[i], cam_t[i], is_right[i] > 0.5))
            for i in range(n)]


def load(path):
    """The keys of a .npz or .json file as a dict of arrays."""
    if path.endswith(".npz"):
        try:
            with np.load(path, allow_pickle=False) as data:
                return {k: data[k] for k in data.files}
        except (ValueError, OSError) as e:
            raise AdapterError("%s: not a NumPy .npz archive (%s)" % (path, e))
    if path.endswith(".json"):
        data = _common.read_json(path)
        if not isinstance(data, dict):
            raise AdapterError("%s: give a JSON map of HaMeR's keys" % path)
        return data
    raise AdapterError("%s: give HaMeR's output as .npz or .json" % path)


def read_samples(args):
    path = args.input
    samples = []
    if os.path.isdir(path):
        names = sorted(n for n in os.listdir(path) if n.endswith((".npz", ".json")))
        if not names:
            raise AdapterError("%s: the folder holds no .npz or .json files" % path)
        for index, name in enumerate(names):
            for t_ns, hand in hands_of(load(os.path.join(path, name)), os.path.join(path, name)):
                samples.append(Sample(index, t_ns, "/" + hand["side"], hand))
    elif os.path.isfile(path):
        for index, (t_ns, hand) in enumerate(hands_of(load(path), path)):
            samples.append(Sample(index, t_ns, "/" + hand["side"], hand))
    else:
        raise AdapterError("%s: no such file or folder" % path)
    return samples


def build_parser():
    return _common.parser("hamer.py", __doc__, "HaMeR's output: a .npz or .json file, or a "
                          "folder of per-frame files", "hamer")


if __name__ == "__main__":
    sys.exit(_common.main("hamer.py", build_parser, read_samples))
