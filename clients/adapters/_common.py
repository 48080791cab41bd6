"""What every tracker adapter shares: its command line, the object's poses and mesh, the pacing,
and the publisher that waits for `toch refine` to subscribe before it sends.

An adapter reads its tracker's output into `Sample`s (one hand at one instant of the input) and
hands them to `publish`. `HELP`, which every adapter's `--help` ends with, says how they run.
"""

import argparse
import json
import math
import os
import sys
import time
from collections import namedtuple

import numpy as np
import zmq

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from toch_client import frame_message, mesh_message  # noqa: E402

import msgpack  # noqa: E402

# Tolerances of docs/PROTOCOL.md's `obj.T`: every entry of R^T R - I and of the last row.
RIGID_TOLERANCE = 1e-3
DEFAULT_WAIT_S = 10.0
# A keypoint farther than this from the world origin is taken for a unit error.
MAX_COORDINATE_M = 10.0
LINGER_MS = 10000

HELP = """\
Every adapter runs the same way:

    /usr/bin/python3 clients/adapters/NAME.py INPUT --endpoint ENDPOINT [--rate HZ]
        [--stream ID] [--object ID --object-poses FILE [--object-mesh FILE]]

Frames (docs/PROTOCOL.md) go out on a PUB socket (a ZeroMQ XPUB, to see the subscription arrive)
that connects to ENDPOINT, or binds it with `--bind`. Nothing is sent until `toch refine` has
subscribed to `frame` (ZeroMQ's slow joiner: a PUB drops what it sends before a subscriber has
joined), at most `--wait-s` seconds.

Timing: frame `i` is due at `start + (t_i - t_0)` for the input's own capture times `t_i`, or at
`start + i / HZ` with `--rate HZ`; the schedule is fixed at the start, so one late frame delays no
other. A frame's `t_ns` is the input's capture time when it has one, else `round(i * 1e9 / HZ)`.

Object poses (`--object-poses`): `T_world_object`, one 4x4 rigid transform per input frame, in
the tracker's world frame (FoundationPose's `ob_in_cam`: the camera frame), metres, row-major. Pose
`i` goes with input frame `i`. Accepted files:
- a folder of per-frame files, taken in name order: `*.txt` (4 rows of 4 numbers, as
  FoundationPose writes them) or `*.npy` (a 4x4 array);
- one `.npy` of shape (N, 4, 4) or (N, 16);
- one `.json`: a list of poses, or a map with the list under `poses`, each pose 4 rows of 4 or 16
  numbers, row-major.
"""

Sample = namedtuple("Sample", "index t_ns stream hand")
Sample.__doc__ = """One hand at one instant of the input.

index: the input frame it comes from (0, 1, ...; the object pose `index` goes with it);
t_ns: its capture time in nanoseconds on the tracker's clock, or None when the input has none;
stream: appended to `--stream` (e.g. "/left"), or "" for the stream itself;
hand: the `hand` map's content, as `toch_client.hand_message` takes it."""


class AdapterError(Exception):
    """A user's error: its message names the cause and the fix. `main` prints it, no traceback."""


def parser(prog, doc, input_help, default_stream):
    """The command line every adapter shares, for the adapter `prog` whose module docstring is
    `doc`: its first paragraph is the description, the rest and this module's own text the
    epilog."""
    head, _, body = doc.strip().partition("\n\n")
    epilog = body + "\n\n" + HELP
    p = argparse.ArgumentParser(prog=prog, description=head, epilog=epilog,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="INPUT", help=input_help)
    p.add_argument("--endpoint", required=True,
                   help="toch refine's input endpoint (its config's input.endpoint), e.g. "
                        "tcp://127.0.0.1:5555")
    p.add_argument("--bind", action="store_true",
                   help="bind ENDPOINT instead of connecting to it (for a toch refine whose "
                        "input.bind is false, as in configs/live.yaml)")
    p.add_argument("--rate", type=float, metavar="HZ",
                   help="publish at HZ frames per second instead of the input's own timing")
    p.add_argument("--stream", default=default_stream, metavar="ID",
                   help="the stream id of the frames (default: %(default)s)")
    p.add_argument("--object", metavar="ID",
                   help="the object's id, as registered with toch refine (--object ID=MESH, the "
                        "config's objects:, or --object-mesh here)")
    p.add_argument("--object-poses", metavar="FILE",
                   help="the object's pose per input frame, T_world_object 4x4 (see below)")
    p.add_argument("--object-mesh", metavar="FILE",
                   help="register the object's mesh (PLY or OBJ, metres, object frame) in-band "
                        "under --object before the first frame")
    p.add_argument("--wait-s", type=float, default=DEFAULT_WAIT_S, metavar="S",
                   help="how long to wait for toch refine to subscribe (default: %(default)s)")
    return p


def check_args(args):
    """The rate and the object options, checked before any input is read."""
    if args.rate is not None and not (math.isfinite(args.rate) and args.rate > 0):
        raise AdapterError("--rate %s: give a rate above 0 frames per second" % args.rate)
    if (args.object is None) != (args.object_poses is None):
        raise AdapterError("--object and --object-poses go together: give the object's id and "
                           "its pose per frame, or neither (the hand alone is passed through)")
    if args.object_mesh is not None and args.object is None:
        raise AdapterError("--object-mesh needs --object ID and --object-poses FILE")


def keypoint_hand(side, keypoints, order, confidence=None, where="hand"):
    """The hand map of 21 keypoints (metres, world frame) in `order` ("mano" or "mediapipe"),
    with an optional confidence per keypoint in [0, 1]; AdapterError naming `where` otherwise."""
    points = np.asarray(keypoints, dtype=float)
    if points.shape != (21, 3):
        raise AdapterError("%s: %s keypoints; give 21 points of x, y, z"
                           % (where, "x".join(map(str, points.shape))))
    if not np.all(np.isfinite(points)):
        raise AdapterError("%s: a keypoint holds NaN or Inf" % where)
    if np.abs(points).max() > MAX_COORDINATE_M:
        raise AdapterError("%s: a keypoint is %.4g m from the origin: are the units "
                           "millimetres? (give --units mm where the adapter has it)"
                           % (where, np.abs(points).max()))
    hand = {"side": side, "keypoints": points, "keypoint_order": order}
    if confidence is not None:
        c = np.asarray(confidence, dtype=float).ravel()
        if c.shape != (21,) or not np.all((c >= 0) & (c <= 1)):
            raise AdapterError("%s: give 21 confidences in [0, 1]" % where)
        hand["confidence"] = c
    return hand


def check_rigid(T, where):
    """T (4x4 array-like) as a float array, or AdapterError naming `where` when it is not a
    finite rigid transform within the protocol's tolerances (a column-major matrix fails on its
    last row)."""
    try:
        T = np.asarray(T, dtype=float)
    except (TypeError, ValueError):
        raise AdapterError("%s: not a 4x4 matrix of numbers" % where)
    if T.shape == (16,):
        T = T.reshape(4, 4)
    if T.shape != (4, 4):
        raise AdapterError("%s: a pose has shape %s; give a 4x4 matrix (or 16 numbers, "
                           "row-major)" % (where, "x".join(map(str, T.shape))))
    if not np.all(np.isfinite(T)):
        raise AdapterError("%s: the pose holds NaN or Inf" % where)
    if np.max(np.abs(T[3] - [0, 0, 0, 1])) > RIGID_TOLERANCE:
        raise AdapterError("%s: the last row is %s, not 0 0 0 1: give T_world_object row-major "
                           "(a column-major matrix has its translation there; transpose it)"
                           % (where, " ".join("%g" % x for x in T[3])))
    R = T[:3, :3]
    if np.max(np.abs(R.T @ R - np.eye(3))) > RIGID_TOLERANCE or np.linalg.det(R) <= 0:
        raise AdapterError("%s: the rotation part is not a rotation (R^T R != I or det R <= 0 "
                           "within %g): give a rigid transform, without scale" % (where,
                                                                                  RIGID_TOLERANCE))
    return T


def read_object_poses(path):
    """T_world_object per frame, an (N, 4, 4) array, from a file or folder as the module says."""
    if os.path.isdir(path):
        names = sorted(n for n in os.listdir(path) if n.endswith((".txt", ".npy")))
        if not names:
            raise AdapterError("%s: the folder holds no .txt or .npy pose files" % path)
        return np.stack([check_rigid(_read_pose_file(os.path.join(path, n)),
                                     os.path.join(path, n)) for n in names])
    if not os.path.isfile(path):
        raise AdapterError("%s: no such file or folder (give the object's poses)" % path)
    if path.endswith(".npy"):
        poses = _load_npy(path)
        if poses.ndim == 2 and poses.shape[1] == 16:
            poses = poses.reshape(-1, 4, 4)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise AdapterError("%s: shape %s; give (N, 4, 4) or (N, 16) for N frames" %
                               (path, poses.shape))
    elif path.endswith(".json"):
        poses = read_json(path)
        if isinstance(poses, dict):
            if "poses" not in poses:
                raise AdapterError("%s: a map without `poses`; give a list of 4x4 poses, or "
                                   "put the list under `poses`" % path)
            poses = poses["poses"]
        if not isinstance(poses, list) or not poses:
            raise AdapterError("%s: give a non-empty list of 4x4 poses" % path)
    elif path.endswith(".txt"):
        poses = [_read_pose_file(path)]
    else:
        raise AdapterError("%s: unknown pose file type; give a folder of .txt/.npy files, an "
                           ".npy of (N, 4, 4) or a .json list" % path)
    return np.stack([check_rigid(T, "%s: pose %d" % (path, i)) for i, T in enumerate(poses)])


def _read_pose_file(path):
    if path.endswith(".npy"):
        return _load_npy(path)
    try:
        return np.loadtxt(path, ndmin=2)
    except ValueError as e:
        raise AdapterError("%s: not a 4x4 matrix of numbers (%s)" % (path, e))


def _load_npy(path):
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError) as e:
        raise AdapterError("%s: not a NumPy .npy array (%s)" % (path, e))


def read_json(path):
    """A JSON document, or AdapterError naming the file and the place of the syntax error."""
    try:
        with open(path) as stream:
            return json.load(stream)
    except OSError as e:
        raise AdapterError("%s: cannot read it (%s)" % (path, e.strerror))
    except ValueError as e:
        raise AdapterError("%s: not valid JSON (%s)" % (path, e))


def read_mesh(path):
    """(vertices (N, 3) float, faces (F, 3) int) of a PLY (ascii or binary) or OBJ file;
    polygons are fan-triangulated, as `toch` reads them (core/include/toch/core/mesh.h)."""
    if not os.path.isfile(path):
        raise AdapterError("%s: no such mesh file" % path)
    lower = path.lower()
    if lower.endswith(".obj"):
        vertices, faces = _read_obj(path)
    elif lower.endswith(".ply"):
        vertices, faces = _read_ply(path)
    else:
        raise AdapterError("%s: give the mesh as .ply or .obj" % path)
    vertices = np.asarray(vertices, dtype=float).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        raise AdapterError("%s: the mesh has no faces" % path)
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise AdapterError("%s: a face index is outside the %d vertices" % (path, len(vertices)))
    if not np.all(np.isfinite(vertices)):
        raise AdapterError("%s: a vertex holds NaN or Inf" % path)
    return vertices, faces


def _fan(polygon):
    return [[polygon[0], polygon[k], polygon[k + 1]] for k in range(1, len(polygon) - 1)]


def _read_obj(path):
    vertices, faces = [], []
    with open(path) as stream:
        for number, line in enumerate(stream, 1):
            fields = line.split()
            try:
                if fields and fields[0] == "v":
                    vertices.append([float(x) for x in fields[1:4]])
                elif fields and fields[0] == "f":
                    polygon = []
                    for field in fields[1:]:
                        index = int(field.split("/")[0])
                        polygon.append(index - 1 if index > 0 else len(vertices) + index)
                    faces.extend(_fan(polygon))
            except ValueError:
                raise AdapterError("%s:%d: not a number in %r" % (path, number, line.strip()))
    return vertices, faces


_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
              "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
              "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
              "float64": "f8"}


def _read_ply(path):
    with open(path, "rb") as stream:
        data = stream.read()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise AdapterError("%s: not a PLY file (no `ply` ... `end_header`)" % path)
    body_start = data.index(b"\n", end) + 1
    elements, fmt = [], None
    for line in data[:end].decode("ascii", "replace").splitlines():
        f = line.split()
        if not f:
            continue
        if f[0] == "format":
            fmt = f[1]
        elif f[0] == "element":
            elements.append((f[1], int(f[2]), []))
        elif f[0] == "property" and elements:
            elements[-1][2].append(f[1:])
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise AdapterError("%s: PLY format %r is not ascii or binary" % (path, fmt))
    vertices, faces = [], []
    if fmt == "ascii":
        tokens = data[body_start:].split()
        at = 0
        for name, count, props in elements:
            for _ in range(count):
                values = []
                for prop in props:
                    if prop[0] == "list":
                        n = int(tokens[at])
                        values.append([int(t) for t in tokens[at + 1:at + 1 + n]])
                        at += 1 + n
                    else:
                        values.append(float(tokens[at]))
                        at += 1
                _ply_element(name, props, values, vertices, faces)
        return vertices, faces
    order = "<" if fmt == "binary_little_endian" else ">"
    at = body_start
    for name, count, props in elements:
        for _ in range(count):
            values = []
            for prop in props:
                if prop[0] == "list":
                    n_type = np.dtype(order + _PLY_TYPES[prop[1]])
                    i_type = np.dtype(order + _PLY_TYPES[prop[2]])
                    n = int(np.frombuffer(data, n_type, 1, at)[0])
                    at += n_type.itemsize
                    values.append(np.frombuffer(data, i_type, n, at).tolist())
                    at += n * i_type.itemsize
                else:
                    t = np.dtype(order + _PLY_TYPES[prop[0]])
                    values.append(float(np.frombuffer(data, t, 1, at)[0]))
                    at += t.itemsize
            _ply_element(name, props, values, vertices, faces)
    return vertices, faces


def _ply_element(name, props, values, vertices, faces):
    names = [p[-1] for p in props]
    if name == "vertex":
        vertices.append([values[names.index(axis)] for axis in "xyz"])
    elif name == "face":
        for key in ("vertex_indices", "vertex_index"):
            if key in names:
                faces.extend(_fan([int(i) for i in values[names.index(key)]]))


class Publisher:
    """An XPUB socket on ENDPOINT that waits for a subscriber to `frame` before sending."""

    def __init__(self, endpoint, bind=False, context=None):
        self.context = context or zmq.Context.instance()
        self.socket = self.context.socket(zmq.XPUB)
        self.socket.setsockopt(zmq.LINGER, LINGER_MS)
        self.socket.setsockopt(zmq.SNDHWM, 0)  # no frame is dropped while toch refine catches up
        try:
            (self.socket.bind if bind else self.socket.connect)(endpoint)
        except zmq.ZMQError as e:
            self.socket.close(0)
            raise AdapterError("--endpoint %s: %s (give a ZeroMQ endpoint such as "
                               "tcp://127.0.0.1:5555)" % (endpoint, e))
        self.endpoint = endpoint

    def wait_for_subscriber(self, timeout_s, topics=(b"frame",)):
        """Returns once subscriptions that match each of `topics` arrived (toch refine makes them
        to `frame` and `object`: wait for `object` too before sending a mesh, so that it is not
        lost); AdapterError after `timeout_s`."""
        deadline = time.monotonic() + timeout_s
        missing = set(topics)
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not self.socket.poll(int(remaining * 1000) + 1):
                raise AdapterError(
                    "no subscriber joined %s within %g s: start `toch refine` with input.endpoint "
                    "%s (input.bind true when this adapter connects, false with --bind), or give "
                    "more --wait-s" % (self.endpoint, timeout_s, self.endpoint))
            event = self.socket.recv()
            if event[:1] == b"\x01":
                missing = {topic for topic in missing if not topic.startswith(event[1:])}
                if not missing:
                    return

    def send(self, topic, payload):
        self.socket.send_multipart([topic, msgpack.packb(payload, use_bin_type=True)])

    def close(self):
        """Closes the socket once what was sent has gone out (at most LINGER_MS)."""
        self.socket.close()


def schedule(samples, rate):
    """The due time of each sample, seconds after the start, and its t_ns."""
    times = [s.t_ns for s in samples]
    if rate is None and any(t is None for t in times):
        raise AdapterError("the input has no capture times: give --rate HZ")
    frames = sorted({s.index for s in samples})
    rank = {index: k for k, index in enumerate(frames)}
    out = []
    for s in samples:
        t_ns = s.t_ns if s.t_ns is not None else int(round(rank[s.index] * 1e9 / rate))
        due = rank[s.index] / rate if rate is not None else (s.t_ns - samples[0].t_ns) * 1e-9
        out.append((due, t_ns))
    return out


def publish(args, samples, log=sys.stdout):
    """Sends `samples` (in input order) as frames to `args.endpoint`, paced as the module says,
    with the object of `--object`/`--object-poses`/`--object-mesh`. Returns the frames sent."""
    if not samples:
        raise AdapterError("%s: the input holds no hand to send" % args.input)
    poses = None
    if args.object_poses is not None:
        poses = read_object_poses(args.object_poses)
        needed = max(s.index for s in samples) + 1
        if len(poses) != needed:
            raise AdapterError("%s: %d object poses for %d input frames: give one pose per "
                               "frame" % (args.object_poses, len(poses), needed))
    mesh = read_mesh(args.object_mesh) if args.object_mesh is not None else None
    times = schedule(samples, args.rate)
    for due, t_ns in times:
        if t_ns < 0 or t_ns > 2 ** 63 - 1:
            raise AdapterError("capture time %d ns is outside 0 .. 2^63-1" % t_ns)

    publisher = Publisher(args.endpoint, args.bind)
    try:
        publisher.wait_for_subscriber(
            args.wait_s, (b"frame", b"object") if mesh is not None else (b"frame",))
        if mesh is not None:
            publisher.send(b"object", mesh_message(args.object, *mesh))
        seqs, late = {}, []
        start = time.monotonic()
        for sample, (due, t_ns) in zip(samples, times):
            delay = start + due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            stream = args.stream + sample.stream
            seq = seqs.get(stream, 0)
            seqs[stream] = seq + 1
            T = poses[sample.index] if poses is not None else None
            publisher.send(b"frame", frame_message(stream, seq, t_ns, sample.hand, args.object,
                                                   T=T))
            late.append(time.monotonic() - start - due)
    finally:
        publisher.close()
    log.write("%s: sent %d frames (%s) to %s; send time after due p50 %.2f ms, max %.2f ms\n"
              % (os.path.basename(sys.argv[0]) or "adapter", len(samples),
                 ", ".join("%s: %d" % kv for kv in sorted(seqs.items())), args.endpoint,
                 1e3 * float(np.median(late)), 1e3 * max(late)))
    return len(samples)


def main(prog, build_parser, read_samples, argv=None):
    """Parses the command line, reads the input with `read_samples(args)` and publishes it; a
    user's error is printed as `prog: error: ...` with exit status 2, never as a traceback."""
    args = build_parser().parse_args(argv)
    try:
        check_args(args)
        publish(args, read_samples(args))
    except AdapterError as e:
        sys.stderr.write("%s: error: %s\n" % (prog, e))
        return 2
    except KeyboardInterrupt:
        return 130
    return 0
