#!/usr/bin/python3
"""Publishes MediaPipe HandLandmarker results to `toch refine` as 21 keypoints.

Input: one JSON document, a list of frames or a map with the list under `frames`. A frame is
either a map of the HandLandmarkerResult's fields, one entry per detected hand:

  {"timestamp_ms": 33.3,
   "handedness": [[{"category_name": "Right", "score": 0.97}], ...],
   "hand_world_landmarks": [[{"x": .., "y": .., "z": ..} x 21], ...],
   "hand_landmarks": [[{"x": .., "y": .., "z": ..} x 21], ...]}          (optional)

or a map with a `hands` list, each hand {"handedness": "Right" (or as above), "score": 0.97
(optional), "world_landmarks": [[x, y, z] x 21], "landmarks": [[x, y, z] x 21] (optional)}.
`world_landmarks` may be spelt `hand_world_landmarks`, `landmarks` `hand_landmarks`; a landmark
is [x, y, z] or {"x", "y", "z"}. Times: `timestamp_ms` or `t_ns` per frame, else --rate.

`world_landmarks` are metres, with the axes of the camera (x right, y down, z away from it) and
their origin at the hand's approximate centre: the hand's shape and rotation, not where it is.
The wrist's place in the camera frame (the world frame of the frames) comes from one of:
- `--wrist-position X Y Z` (m): the wrist landmark is put at that fixed point in every frame.
  The hand then turns and flexes but never moves: for a hand held in place, or for testing.
- `--intrinsics FX FY CX CY --image-size W H` (pixels) with the image `landmarks` (x, y
  normalised to the image's width and height): the translation t is the least-squares solution
  of the 42 pinhole equations u_i = FX (X_i + t_x) / (Z_i + t_z) + CX (and the same for v), linear
  in t once multiplied out. The distance comes from the hand's size in the image against its
  metric size in `world_landmarks`, so it carries MediaPipe's hand-size error (a hand 10 % larger
  than MediaPipe's model comes out about 10 % too near); a frame without image landmarks, or
  with the hand behind the camera, is an error.

Handedness: MediaPipe labels the hand as seen in a mirrored (selfie) image; `--swap-handedness`
swaps the labels for an unmirrored camera image. The stream is `ID/right` or `ID/left` (the first
hand of each side per frame), `keypoint_order: "mediapipe"` (MediaPipe's 21 landmarks: wrist,
then thumb CMC, MCP, IP, tip, index MCP, PIP, DIP, tip, middle, ring, pinky alike), and the
hand's handedness score, where given, as every keypoint's confidence.
"""

import sys

import numpy as np

import _common
from _common import AdapterError, Sample

WRIST = 0


def _points(value, what):
    """(21, 3) from a list of [x, y, z] or of {"x", "y", "z"}."""
    if isinstance(value, list) and value and isinstance(value[0], dict):
        try:
            value = [[p["x"], p["y"], p["z"]] for p in value]
        except KeyError as e:
            raise AdapterError("%s: a landmark lacks %s" % (what, e))
    try:
        points = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise AdapterError("%s: not a list of 21 [x, y, z]" % what)
    if points.shape != (21, 3) or not np.all(np.isfinite(points)):
        raise AdapterError("%s: give 21 finite [x, y, z] landmarks (got shape %s)"
                           % (what, "x".join(map(str, points.shape))))
    return points


def _handedness(value, what):
    """(side, score or None) from "Right", {"category_name": ..}, or [[{...}]] forms."""
    while isinstance(value, list) and value:
        value = value[0]
    score = None
    if isinstance(value, dict):
        score = value.get("score")
        value = value.get("category_name", value.get("label"))
    if not isinstance(value, str) or value.lower() not in ("right", "left"):
        raise AdapterError("%s: handedness %r is not Right or Left" % (what, value))
    return value.lower(), score


def frame_hands(frame, where):
    """[(side, score, world (21, 3), image (21, 3) or None)] of one frame."""
    if "hands" in frame:
        hands = []
        for k, hand in enumerate(frame["hands"]):
            w = "%s: hand %d" % (where, k)
            world = hand.get("world_landmarks", hand.get("hand_world_landmarks"))
            if world is None:
                raise AdapterError("%s: no world_landmarks" % w)
            side, score = _handedness(hand.get("handedness"), w)
            image = hand.get("landmarks", hand.get("hand_landmarks"))
            hands.append((side, hand.get("score", score), _points(world, w + ": world_landmarks"),
                          None if image is None else _points(image, w + ": landmarks")))
        return hands
    worlds = frame.get("hand_world_landmarks", frame.get("world_landmarks"))
    if worlds is None:
        raise AdapterError("%s: neither `hands` nor `hand_world_landmarks`" % where)
    labels = frame.get("handedness", [])
    images = frame.get("hand_landmarks", frame.get("landmarks"))
    if len(labels) != len(worlds) or (images is not None and len(images) != len(worlds)):
        raise AdapterError("%s: handedness, hand_world_landmarks and hand_landmarks must list "
                           "the same hands" % where)
    out = []
    for k, world in enumerate(worlds):
        w = "%s: hand %d" % (where, k)
        side, score = _handedness(labels[k], w)
        out.append((side, score, _points(world, w + ": hand_world_landmarks"),
                    None if images is None else _points(images[k], w + ": hand_landmarks")))
    return out


def translation_from_image(world, image_normalised, intrinsics, image_size):
    """t (3,) such that world + t projects onto the image landmarks, least squares.
    intrinsics (fx, fy, cx, cy) and image_size (W, H) in pixels; None when the hand would lie
    behind the camera."""
    fx, fy, cx, cy = intrinsics
    u = image_normalised[:, 0] * image_size[0]
    v = image_normalised[:, 1] * image_size[1]
    X, Y, Z = world[:, 0], world[:, 1], world[:, 2]
    zeros = np.zeros_like(X)
    # fx (X + tx) - (u - cx)(Z + tz) = 0  ->  fx tx - (u - cx) tz = (u - cx) Z - fx X
    A = np.concatenate([np.stack([fx + zeros, zeros, -(u - cx)], axis=1),
                        np.stack([zeros, fy + zeros, -(v - cy)], axis=1)])
    b = np.concatenate([(u - cx) * Z - fx * X, (v - cy) * Z - fy * Y])
    t = np.linalg.lstsq(A, b, rcond=None)[0]
    if np.any(Z + t[2] <= 0):
        return None
    return t


def place(world, image, args, where):
    """The 21 landmarks in the camera frame."""
    if args.wrist_position is not None:
        return world - world[WRIST] + np.asarray(args.wrist_position, dtype=float)
    if image is None:
        raise AdapterError("%s: no image landmarks to place the hand with --intrinsics: give "
                           "`landmarks`, or use --wrist-position" % where)
    t = translation_from_image(world, image, args.intrinsics, args.image_size)
    if t is None:
        raise AdapterError("%s: the image landmarks put the hand behind the camera: check "
                           "--intrinsics and --image-size" % where)
    return world + t


def read_samples(args):
    if (args.wrist_position is None) == (args.intrinsics is None):
        raise AdapterError("give one way to place the wrist: --wrist-position X Y Z, or "
                           "--intrinsics FX FY CX CY with --image-size W H")
    if args.intrinsics is not None and args.image_size is None:
        raise AdapterError("--intrinsics needs --image-size W H (the image landmarks are "
                           "normalised to it)")
    document = _common.read_json(args.input)
    frames = document.get("frames") if isinstance(document, dict) else document
    if not isinstance(frames, list):
        raise AdapterError("%s: give a list of frames, or a map with `frames`" % args.input)
    samples = []
    for index, frame in enumerate(frames):
        where = "%s: frame %d" % (args.input, index)
        if not isinstance(frame, dict):
            raise AdapterError("%s: not a map" % where)
        if "t_ns" in frame:
            t_ns = int(frame["t_ns"])
        elif "timestamp_ms" in frame:
            t_ns = int(round(float(frame["timestamp_ms"]) * 1e6))
        else:
            t_ns = None
        seen = set()
        for side, score, world, image in frame_hands(frame, where):
            if args.swap_handedness:
                side = "left" if side == "right" else "right"
            if side in seen:
                continue
            seen.add(side)
            keypoints = place(world, image, args, where)
            confidence = None if score is None else [float(score)] * 21
            samples.append(Sample(index, t_ns, "/" + side, _common.keypoint_hand(
                side, keypoints, "mediapipe", confidence, where)))
    return samples


def build_parser():
    p = _common.parser("mediapipe.py", __doc__, "MediaPipe HandLandmarker results (.json)",
                       "mediapipe")
    p.add_argument("--wrist-position", type=float, nargs=3, metavar=("X", "Y", "Z"),
                   help="put the wrist at this point of the camera frame, metres")
    p.add_argument("--intrinsics", type=float, nargs=4, metavar=("FX", "FY", "CX", "CY"),
                   help="the camera's pinhole intrinsics, pixels: place the hand from its "
                        "image landmarks")
    p.add_argument("--image-size", type=float, nargs=2, metavar=("W", "H"),
                   help="the image's width and height, pixels (with --intrinsics)")
    p.add_argument("--swap-handedness", action="store_true",
                   help="swap Right and Left (for an image that was not mirrored)")
    return p


if __name__ == "__main__":
    sys.exit(_common.main("mediapipe.py", build_parser, read_samples))
