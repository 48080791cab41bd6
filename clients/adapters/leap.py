#!/usr/bin/python3
"""Publishes Leap Motion hand frames to `toch refine` as MANO's 21 keypoints.

Input: a recording of Leap frames (protocol version 6, as `leapjs-playback` records them): one
JSON document `{"metadata": {...}, "frames": [...]}`, plain or compressed with LZString's
`compressToBase64` (the recorder's `.json.lz`). Each frame carries `timestamp` (microseconds),
`hands[]` (`id`, `type` "left"/"right", `palmPosition`, `direction`, `confidence`) and
`pointables[]` (`handId`, `type` 0 thumb ... 4 pinky, `mcpPosition`, `pipPosition`,
`dipPosition`, `tipPosition`), positions in millimetres in the device's frame.

Joints: MANO's 21 keypoints (order "mano": the wrist; index, middle, pinky, ring, thumb joints
1-3; the tips of thumb, index, middle, ring, pinky) are Leap's per finger mcp -> joint 1, pip ->
joint 2, dip -> joint 3, tip -> tip. For the thumb, whose metacarpal Leap models with zero
length, `mcpPosition` is the carpometacarpal joint, `pipPosition` the MCP and `dipPosition` the
IP joint: MANO's thumb 1, 2 and 3. Leap gives no wrist joint: it is placed behind the middle
finger's knuckle along the hand's `direction` (palm towards fingers), at WRIST_RATIO times the
middle finger's proximal phalanx (|pip - mcp|); 1.96 is that ratio in toch's default hand. It
follows the hand's size and direction but not a bent wrist (Leap's `direction` is the palm's).

Frames: millimetres become metres. The world frame is Leap's device frame (origin at the
device's centre, x to the right, y up from the device, z towards the user; right-handed), or,
with `--device-pose FILE`, the frame of T_world_device (one 4x4 rigid transform, as
--object-poses reads them: .txt, .npy or .json): p_world = T_world_device * p_device. Each hand
goes to the stream `ID/right` or `ID/left` (the first hand of each side in a frame), with the
hand's `confidence` as every keypoint's confidence.
"""

import json
import sys
from collections import namedtuple

import numpy as np

import _common
import lzstring
from _common import AdapterError, Sample

MM_TO_M = 1e-3
US_TO_NS = 1000
WRIST_RATIO = 1.96
# MANO's finger order of joints 1-15 (index, middle, pinky, ring, thumb), as Leap finger types.
MANO_FINGERS = (1, 2, 4, 3, 0)
# The tips' order (thumb, index, middle, ring, pinky), as Leap finger types.
MANO_TIPS = (0, 1, 2, 3, 4)
FINGER_NAMES = ("thumb", "index", "middle", "ring", "pinky")

LeapHand = namedtuple("LeapHand", "t_ns side keypoints confidence")
LeapHand.__doc__ = """One hand of one Leap frame: t_ns (int), side ("right"/"left"), keypoints
(21, 3) in MANO's order, metres, world frame; confidence in [0, 1]."""


def read_document(path):
    """The JSON document of a Leap recording, plain or LZString-compressed base64."""
    try:
        with open(path) as stream:
            text = stream.read()
    except OSError as e:
        raise AdapterError("%s: cannot read it (%s)" % (path, e.strerror))
    except UnicodeDecodeError:
        raise AdapterError("%s: not text (give a Leap recording: JSON, or LZString base64)" % path)
    stripped = text.lstrip()
    if not stripped.startswith("{"):
        try:
            stripped = lzstring.decompress_from_base64(stripped)
        except lzstring.LZStringError as e:
            raise AdapterError("%s: neither JSON nor LZString base64 (%s)" % (path, e))
    try:
        document = json.loads(stripped)
    except ValueError as e:
        raise AdapterError("%s: the recording's JSON is invalid (%s)" % (path, e))
    if not isinstance(document, dict) or not isinstance(document.get("frames"), list):
        raise AdapterError("%s: no `frames` list: give a Leap recording "
                           "{\"metadata\": ..., \"frames\": [...]}" % path)
    return document


def _vec(value, what):
    v = np.asarray(value, dtype=float) if isinstance(value, list) else None
    if v is None or v.shape != (3,) or not np.all(np.isfinite(v)):
        raise AdapterError("%s: expected 3 finite numbers, got %r" % (what, value))
    return v


def hand_keypoints_mm(hand, pointables, where="hand"):
    """MANO's 21 keypoints (21, 3), millimetres, device frame, of one Leap hand and the
    pointables of its fingers (those whose `handId` is the hand's `id`)."""
    fingers = {}
    for p in pointables:
        if p.get("handId") == hand.get("id") and not p.get("tool", False):
            fingers.setdefault(p.get("type"), p)
    missing = [FINGER_NAMES[t] for t in range(5) if t not in fingers]
    if missing:
        raise AdapterError("%s: no pointable for the %s (each hand needs its 5 fingers, types "
                           "0-4)" % (where, ", ".join(missing)))
    joints = {t: [_vec(fingers[t].get(k), "%s: %s %s" % (where, FINGER_NAMES[t], k))
                  for k in ("mcpPosition", "pipPosition", "dipPosition", "tipPosition")]
              for t in range(5)}
    direction = _vec(hand.get("direction"), where + ": direction")
    norm = np.linalg.norm(direction)
    if norm < 1e-6:
        raise AdapterError("%s: the hand's direction is zero" % where)
    middle_mcp, middle_pip = joints[2][0], joints[2][1]
    wrist = middle_mcp - direction / norm * WRIST_RATIO * np.linalg.norm(middle_pip - middle_mcp)
    points = [wrist]
    for t in MANO_FINGERS:
        points.extend(joints[t][:3])
    points.extend(joints[t][3] for t in MANO_TIPS)
    return np.array(points)


def device_to_world(points_mm, T_world_device):
    """Device-frame millimetres (..., 3) to world-frame metres."""
    p = np.asarray(points_mm, dtype=float) * MM_TO_M
    return p @ T_world_device[:3, :3].T + T_world_device[:3, 3]


def read_hands(path, T_world_device=None):
    """[(frame index, LeapHand)] of a Leap recording, in frame order: the first hand of each
    side per frame."""
    T = np.eye(4) if T_world_device is None else T_world_device
    out = []
    for index, frame in enumerate(read_document(path)["frames"]):
        where = "%s: frame %d" % (path, index)
        if not isinstance(frame, dict):
            raise AdapterError("%s: not a map" % where)
        if not isinstance(frame.get("timestamp"), (int, float)):
            raise AdapterError("%s: no `timestamp` (microseconds)" % where)
        seen = set()
        for hand in frame.get("hands", []):
            side = hand.get("type")
            if side not in ("right", "left"):
                raise AdapterError("%s: hand type %r is not right or left" % (where, side))
            if side in seen:
                continue
            seen.add(side)
            confidence = float(hand.get("confidence", 1.0))
            keypoints = device_to_world(
                hand_keypoints_mm(hand, frame.get("pointables", []), where), T)
            out.append((index, LeapHand(int(round(frame["timestamp"] * US_TO_NS)), side,
                                        keypoints, min(max(confidence, 0.0), 1.0))))
    return out


def load_recording(path, side="right"):
    """(t_ns (N,) int64, keypoints (N, 21, 3) metres in the device frame, MANO order) of the
    frames of `path` that hold a hand of `side`: the loader for other programs and tests."""
    hands = [h for _, h in read_hands(path) if h.side == side]
    return (np.array([h.t_ns for h in hands], dtype=np.int64),
            np.array([h.keypoints for h in hands]).reshape(-1, 21, 3))


def read_samples(args):
    T = None
    if args.device_pose is not None:
        poses = _common.read_object_poses(args.device_pose)
        if len(poses) != 1:
            raise AdapterError("--device-pose %s: %d poses; give one T_world_device"
                               % (args.device_pose, len(poses)))
        T = poses[0]
    return [Sample(index, h.t_ns, "/" + h.side,
                   _common.keypoint_hand(h.side, h.keypoints, "mano", [h.confidence] * 21,
                                         "%s: frame %d" % (args.input, index)))
            for index, h in read_hands(args.input, T)]


def build_parser():
    p = _common.parser("leap.py", __doc__, "a Leap recording (.json, or .json.lz)", "leap")
    p.add_argument("--device-pose", metavar="FILE",
                   help="T_world_device, one 4x4 (default: the world is the device's frame)")
    return p


if __name__ == "__main__":
    sys.exit(_common.main("leap.py", build_parser, read_samples))
