#!/usr/bin/python3
"""Publishes any tracker's 21 hand keypoints per frame, from a CSV or JSON file, to `toch refine`.

CSV: one row per frame, comma-separated, an optional header row (any row whose first field is
not a number), `#` comment lines and blank lines skipped:

  t, x0, y0, z0, x1, y1, z1, ..., x20, y20, z20[, c0, c1, ..., c20]

`t` is the capture time in seconds (a header naming the first column `t_ns` makes it
nanoseconds); x, y, z are keypoint k's position in the world frame, in --units; the optional
c0..c20 are confidences in [0, 1]. Keypoint k is the k-th of --order: "mano" (the wrist; index,
middle, pinky, ring, thumb joints 1-3; the tips of thumb, index, middle, ring, pinky) or
"mediapipe" (MediaPipe's 21 landmarks).

JSON: a list of frames, or a map with the list under `frames`; each frame {"t": seconds (or
"t_ns"), "keypoints": [[x, y, z] x 21], "confidence": [21 values] (optional)}.

Every frame goes to the stream `ID/SIDE` (--side, default right). CSV rows always carry `t`;
JSON frames carry it in every frame or in none, and without it give --rate.
"""

import csv
import math
import sys

import numpy as np

import _common
from _common import AdapterError, Sample

UNITS = {"m": 1.0, "mm": 1e-3}
NUM_COORDINATES = 63


def _number(text, where):
    try:
        value = float(text)
    except ValueError:
        raise AdapterError("%s: %r is not a number" % (where, text))
    if not math.isfinite(value):
        raise AdapterError("%s: %r is not finite" % (where, text))
    return value


def column_names(with_confidence):
    names = ["t"] + ["%s%d" % (axis, k) for k in range(21) for axis in "xyz"]
    return names + ["c%d" % k for k in range(21)] if with_confidence else names


def parse_csv(lines, path="input"):
    """[(t_ns or None, keypoints (21, 3) as given, confidence (21,) or None)] of CSV lines."""
    rows, time_scale = [], 1e9
    for number, fields in enumerate(csv.reader(lines), 1):
        where = "%s:%d" % (path, number)
        fields = [f.strip() for f in fields]
        if not fields or fields == [""] or fields[0].startswith("#"):
            continue
        try:
            float(fields[0])
        except ValueError:
            if rows:
                raise AdapterError("%s: a header row after the data (%r)" % (where, fields[0]))
            if fields[0] not in ("t", "t_ns"):
                raise AdapterError("%s: the first column must be `t` (seconds) or `t_ns`, not "
                                   "%r" % (where, fields[0]))
            if len(fields) not in (1 + NUM_COORDINATES, 22 + NUM_COORDINATES) or \
                    fields[1:] != column_names(len(fields) > 64)[1:]:
                raise AdapterError("%s: the header must be t, x0, y0, z0, ..., z20 "
                                   "[, c0, ..., c20]" % where)
            time_scale = 1.0 if fields[0] == "t_ns" else 1e9
            continue
        if len(fields) not in (1 + NUM_COORDINATES, 22 + NUM_COORDINATES):
            raise AdapterError("%s: %d columns; give t and 63 coordinates (64), or 63 "
                               "coordinates and 21 confidences (85)" % (where, len(fields)))
        values = [_number(f, "%s, column %s" % (where, name))
                  for f, name in zip(fields, column_names(len(fields) > 64))]
        t_ns = int(round(values[0] * time_scale))
        if rows and rows[-1][0] >= t_ns:
            raise AdapterError("%s: t does not increase (%s after the previous row's); give "
                               "the rows in time order" % (where, fields[0]))
        confidence = np.array(values[64:]) if len(values) > 64 else None
        rows.append((t_ns, np.array(values[1:64]).reshape(21, 3), confidence))
    return rows


def parse_json(document, path="input"):
    """The same rows as `parse_csv`, from the JSON form."""
    frames = document.get("frames") if isinstance(document, dict) else document
    if not isinstance(frames, list):
        raise AdapterError("%s: give a list of frames, or a map with `frames`" % path)
    rows = []
    for index, frame in enumerate(frames):
        where = "%s: frame %d" % (path, index)
        if not isinstance(frame, dict) or "keypoints" not in frame:
            raise AdapterError("%s: give {\"t\": s, \"keypoints\": [[x, y, z] x 21]}" % where)
        t_ns = None
        if "t_ns" in frame:
            t_ns = int(frame["t_ns"])
        elif "t" in frame:
            t_ns = int(round(_number(frame["t"], where + ": t") * 1e9))
        try:
            points = np.asarray(frame["keypoints"], dtype=float)
        except (TypeError, ValueError):
            raise AdapterError("%s: keypoints are not numbers" % where)
        confidence = frame.get("confidence")
        rows.append((t_ns, points, None if confidence is None else np.asarray(confidence,
                                                                              dtype=float)))
    times = [r[0] for r in rows]
    if any(t is None for t in times) and any(t is not None for t in times):
        raise AdapterError("%s: some frames have times and some not: give all or none" % path)
    return rows


def read_samples(args):
    if args.input.endswith(".json"):
        rows = parse_json(_common.read_json(args.input), args.input)
    else:
        try:
            with open(args.input, newline="") as stream:
                rows = parse_csv(stream, args.input)
        except OSError as e:
            raise AdapterError("%s: cannot read it (%s)" % (args.input, e.strerror))
    scale = UNITS[args.units]
    return [Sample(index, t_ns, "/" + args.side, _common.keypoint_hand(
        args.side, points * scale, args.order, confidence, "%s: frame %d" % (args.input, index)))
        for index, (t_ns, points, confidence) in enumerate(rows)]


def build_parser():
    p = _common.parser("keypoints_csv.py", __doc__, "the keypoints, .csv or .json", "keypoints")
    p.add_argument("--order", choices=("mano", "mediapipe"), default="mano",
                   help="the keypoints' order (default: %(default)s)")
    p.add_argument("--units", choices=sorted(UNITS), default="m",
                   help="the coordinates' unit (default: %(default)s)")
    p.add_argument("--side", choices=("right", "left"), default="right",
                   help="the hand's side (default: %(default)s)")
    return p


if __name__ == "__main__":
    sys.exit(_common.main("keypoints_csv.py", build_parser, read_samples))
