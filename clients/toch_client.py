#!/usr/bin/python3
"""A tracker adapter for toch-stream: the example any tracker copies.

It publishes `frame` messages (docs/PROTOCOL.md) on an XPUB socket and reads `refined`, `stats`
and `ready` messages from `toch refine`. It needs only Debian's python3-zmq and python3-msgpack.

`wait_ready` returns once `toch refine` has subscribed to the frames and the objects (seen on the
XPUB socket) and its `ready` message has come through the output: from then on no frame is lost
to ZeroMQ's slow joiner. When `toch refine` restarts (a new `instance` in `ready`), the client registers its
in-band objects again by itself.

    from toch_client import TochClient
    client = TochClient(frames="tcp://127.0.0.1:5555", refined="tcp://127.0.0.1:5556")
    client.wait_ready(timeout_s=30)                          # toch refine is up and subscribed
    client.register_object("mug", vertices, faces)          # once, or list it in live.yaml
    client.send_frame("cam0/right", seq, t_ns, hand, "mug", q_wxyz, t)   # or T=4x4, or no object
    refined = client.receive(timeout_ms=100)                 # ("refined", {...}) or None

The hand may carry `pose` (flat or mean pose space), `pca` with `global_orient`, or `rotmats`, and
a wrist-centred `trans` (docs/PROTOCOL.md, revision 1.1), or instead of parameters 21 `keypoints`
(MANO's or MediaPipe's order, with confidences) or the hand model's `vertices` (revision 1.2). Run as a script it replays a recording
of MANO parameters from a JSON-lines file, one frame per line: {"stream", "seq", "t_ns", "hand":
{"side", "pose" | "pca" + "global_orient" | "rotmats", "betas", "trans", ...}, "obj": {"id",
"q_wxyz" + "t" | "T"}}, "obj" optional.
"""

import argparse
import json
import sys
import time

import msgpack
import zmq
import zmq.auth

VERSION = 1


def hand_message(hand):
    """The `hand` map of a frame from a dict with `side` and one form of the hand (revision 1.2):
    MANO's parameters `betas`, `trans` and one pose form, `pose` [48] axis-angle, `pca` [k] with
    `global_orient` [3], or `rotmats` [16][9] (row-major 3x3 per joint), optionally `pose_space`
    ("flat", or "mean" when MANO's hands_mean must be added) and `trans_origin` ("mano", or
    "wrist" for manopth's center_idx=0); or points, `keypoints` [21][3] (metres) with optional
    `keypoint_order` ("mano" or "mediapipe") and `confidence` [21], or `vertices` [V][3] of the
    hand model, with `betas` optional. `return_vertices` asks for the refined hand's vertices.
    The keys go out as given; docs/PROTOCOL.md says which form wins when several are present."""
    points = ("keypoints" in hand or "vertices" in hand) and not any(
        key in hand for key in ("pose", "pca", "rotmats"))
    out = {"side": hand.get("side", "right")}
    if not points or "betas" in hand:
        out["betas"] = [float(x) for x in hand.get("betas", [0.0] * 10)]
    if not points or "trans" in hand:
        out["trans"] = [float(x) for x in hand.get("trans", [0.0] * 3)]
    if "rotmats" in hand:
        out["rotmats"] = [[float(x) for x in _flat(rotation)] for rotation in hand["rotmats"]]
    if "pca" in hand:
        out["pca"] = [float(x) for x in hand["pca"]]
        out["global_orient"] = [float(x) for x in hand.get("global_orient", [0.0] * 3)]
    if "pose" in hand or not (points or "rotmats" in hand or "pca" in hand):
        out["pose"] = [float(x) for x in hand.get("pose", [0.0] * 48)]
    for key in ("keypoints", "vertices"):
        if key in hand:
            out[key] = [[float(x) for x in row] for row in hand[key]]
    if "confidence" in hand:
        out["confidence"] = [float(x) for x in hand["confidence"]]
    for key in ("pose_space", "trans_origin", "keypoint_order"):
        if key in hand:
            out[key] = str(hand[key])
    if hand.get("return_vertices"):
        out["return_vertices"] = True
    return out


def _flat(rotation):
    """A 3x3 rotation (nested lists or an array) as 9 row-major values."""
    values = []
    for row in rotation:
        if isinstance(row, (list, tuple)) or hasattr(row, "__len__"):
            values.extend(row)
        else:
            values.append(row)
    return values


def object_message(object_id, q_wxyz=None, t=None, T=None):
    """The `obj` map: the object's pose as T_world_object, either a quaternion in w, x, y, z
    order and a translation, or `T`, a 4x4 rigid transform (nested rows or 16 values, row-major)."""
    out = {"id": object_id}
    if T is not None:
        out["T"] = [float(x) for x in _flat(T)]
    else:
        out["q_wxyz"] = [float(x) for x in (q_wxyz if q_wxyz is not None else (1, 0, 0, 0))]
        out["t"] = [float(x) for x in (t if t is not None else (0, 0, 0))]
    return out


def mesh_message(object_id, vertices, faces):
    """The payload of an `object` message: the mesh (vertex rows x, y, z in metres in the
    object's frame; triangle rows of vertex indices) registered under `object_id`."""
    return {"v": VERSION, "id": object_id,
            "verts": [float(x) for row in vertices for x in row],
            "faces": [int(i) for row in faces for i in row]}


def frame_message(stream, seq, t_ns, hand, object_id=None, q_wxyz=(1, 0, 0, 0), t=(0, 0, 0),
                  T=None):
    """The payload of one `frame`: the hand in one of MANO's forms (`hand_message`), the object's
    pose (`object_message`), or no object at all when `object_id` is None (the hand is then
    smoothed and passed through)."""
    message = {
        "v": VERSION,
        "stream": stream,
        "seq": int(seq),
        "t_ns": int(t_ns),
        "hand": hand_message(hand),
    }
    if object_id is not None:
        message["obj"] = object_message(object_id, q_wxyz, t, T)
    return message


class NotReady(RuntimeError):
    """`toch refine` did not become ready in time."""


class TochClient:
    """Publishes frames to `toch refine` and receives what it publishes."""

    def __init__(self, frames="tcp://127.0.0.1:5555", refined="tcp://127.0.0.1:5556",
                 bind_frames=True, bind_refined=False, context=None, curve_server_key=None,
                 curve_secret_key=None):
        """With `curve_server_key` (the service's public key file) and `curve_secret_key` (this
        client's secret key file, both from `toch keygen`), both sockets are CURVE clients of a
        service with `security.curve` enabled."""
        self.context = context or zmq.Context.instance()
        self.pub = self.context.socket(zmq.XPUB)
        self.pub.setsockopt(zmq.LINGER, 0)
        self.sub = self.context.socket(zmq.SUB)
        self.sub.setsockopt(zmq.LINGER, 0)
        if curve_server_key is not None:
            server_public, _ = zmq.auth.load_certificate(curve_server_key)
            public, secret = zmq.auth.load_certificate(curve_secret_key)
            for socket in (self.pub, self.sub):
                socket.curve_serverkey = server_public
                socket.curve_publickey = public
                socket.curve_secretkey = secret
        for topic in (b"refined", b"stats", b"ready"):
            self.sub.setsockopt(zmq.SUBSCRIBE, topic)
        self.topics = set()       # the topics toch refine subscribed to, as the XPUB saw them
        self.instance = None      # the `instance` of the last `ready` seen
        self.objects = {}         # id -> the object message, registered again after a restart
        (self.pub.bind if bind_frames else self.pub.connect)(frames)
        (self.sub.bind if bind_refined else self.sub.connect)(refined)
        self.frames_endpoint = self.pub.getsockopt_string(zmq.LAST_ENDPOINT)
        self.refined_endpoint = self.sub.getsockopt_string(zmq.LAST_ENDPOINT)

    def wait_ready(self, timeout_s=30.0):
        """Returns the service's `ready` message once `toch refine` has subscribed to the frames
        and its output reaches this client; raises NotReady after `timeout_s`. Messages other
        than `ready` that arrive meanwhile are dropped."""
        deadline = time.monotonic() + timeout_s
        ready = None
        while not (self.subscribed and ready):
            remaining_ms = int((deadline - time.monotonic()) * 1000)
            if remaining_ms <= 0:
                raise NotReady(
                    "toch refine is not ready after %g s (%s): start it with input.endpoint %s "
                    "and output.endpoint %s" % (
                        timeout_s, "no ready message" if self.subscribed else
                        "it never subscribed to the frames", self.frames_endpoint,
                        self.refined_endpoint))
            poller = zmq.Poller()
            poller.register(self.pub, zmq.POLLIN)
            poller.register(self.sub, zmq.POLLIN)
            events = dict(poller.poll(min(remaining_ms, 100)))
            if self.pub in events:
                self._read_subscriptions()
            if self.sub in events:
                topic, payload = self.sub.recv_multipart()
                if topic == b"ready":
                    ready = self._on_ready(msgpack.unpackb(payload, raw=False))
        return ready

    def register_object(self, object_id, vertices, faces):
        """Registers a mesh (metres, in the object's frame) in-band; toch repairs a scan's few
        defects (reversed faces, small holes, duplicated faces) and refuses a sheet. The client
        keeps it and registers it again when the service restarts."""
        payload = mesh_message(object_id, vertices, faces)
        self.objects[object_id] = payload
        self.pub.send_multipart([b"object", msgpack.packb(payload, use_bin_type=True)])

    def send_frame(self, stream, seq, t_ns, hand, object_id=None, q_wxyz=(1, 0, 0, 0),
                   t=(0, 0, 0), T=None):
        """Publishes one frame (`frame_message`); `object_id` None sends the hand alone."""
        payload = frame_message(stream, seq, t_ns, hand, object_id, q_wxyz, t, T)
        self.pub.send_multipart([b"frame", msgpack.packb(payload, use_bin_type=True)])

    def receive(self, timeout_ms=100):
        """The next (topic, payload dict), or None when nothing arrived in time. A `ready` from a
        restarted service re-registers the client's objects before it is returned."""
        self._read_subscriptions()
        if not self.sub.poll(timeout_ms):
            return None
        topic, payload = self.sub.recv_multipart()
        message = msgpack.unpackb(payload, raw=False)
        if topic == b"ready":
            self._on_ready(message)
        return topic.decode(), message

    @property
    def subscribed(self):
        """Whether toch refine's subscriptions to `frame` and `object` have both arrived: from then
        on neither a frame nor an object message is lost to ZeroMQ's slow joiner."""
        return all(any(topic.startswith(t) for t in self.topics) for topic in (b"frame", b"object"))

    def forget_subscriptions(self):
        """Forgets the subscriptions seen, as when the frame socket is opened again."""
        self.topics.clear()

    def _read_subscriptions(self):
        """Notes the (un)subscriptions that reached the XPUB socket."""
        while self.pub.poll(0):
            event = self.pub.recv()
            if event[:1] == b"\x01":
                self.topics.add(event[1:])
            else:
                self.topics.discard(event[1:])

    def _on_ready(self, ready):
        if self.instance is not None and ready.get("instance") != self.instance:
            for payload in self.objects.values():
                self.pub.send_multipart([b"object", msgpack.packb(payload, use_bin_type=True)])
        self.instance = ready.get("instance")
        return ready

    def close(self):
        self.pub.close()
        self.sub.close()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("frames_jsonl", help="one frame per line, as in the module docstring")
    parser.add_argument("--frames", default="tcp://127.0.0.1:5555", help="endpoint to bind")
    parser.add_argument("--refined", default="tcp://127.0.0.1:5556", help="endpoint to connect")
    parser.add_argument("--fps", type=float, default=30.0, help="publishing rate")
    parser.add_argument("--wait-s", type=float, default=30.0,
                        help="how long to wait for toch refine to be ready")
    args = parser.parse_args(argv)
    client = TochClient(args.frames, args.refined)
    try:
        client.wait_ready(args.wait_s)
    except NotReady as e:
        print("toch_client: %s" % e, file=sys.stderr)
        return 1
    with open(args.frames_jsonl) as stream:
        for line in stream:
            f = json.loads(line)
            obj = f.get("obj")
            if obj is None:
                client.send_frame(f["stream"], f["seq"], f["t_ns"], f["hand"])
            else:
                client.send_frame(f["stream"], f["seq"], f["t_ns"], f["hand"], obj["id"],
                                  obj.get("q_wxyz", (1, 0, 0, 0)), obj.get("t", (0, 0, 0)),
                                  obj.get("T"))
            reply = client.receive(timeout_ms=int(1000 / args.fps))
            if reply:
                print(json.dumps({"topic": reply[0], **reply[1]}))
    client.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
