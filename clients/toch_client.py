#!/usr/bin/python3
"""A tracker adapter for toch-stream: the example any tracker copies.

It publishes `frame` messages (docs/PROTOCOL.md) on a PUB socket and reads `refined` and `stats`
messages from `toch refine`. It needs only Debian's python3-zmq and python3-msgpack.

    from toch_client import TochClient
    client = TochClient(frames="tcp://127.0.0.1:5555", refined="tcp://127.0.0.1:5556")
    client.register_object("mug", vertices, faces)          # once, or list it in live.yaml
    client.send_frame("cam0/right", seq, t_ns, hand, "mug", q_wxyz, t)
    refined = client.receive(timeout_ms=100)                 # ("refined", {...}) or None

Run as a script it replays a recording of MANO parameters from a JSON-lines file, one frame per
line: {"stream", "seq", "t_ns", "hand": {"side", "pose", "betas", "trans"}, "obj": {...}}.
"""

import argparse
import json
import sys
import time

import msgpack
import zmq

VERSION = 1


def frame_message(stream, seq, t_ns, hand, object_id, q_wxyz, t):
    """The payload of one `frame`: the hand in MANO's convention, the object's pose as
    T_world_object with the quaternion in w, x, y, z order."""
    return {
        "v": VERSION,
        "stream": stream,
        "seq": int(seq),
        "t_ns": int(t_ns),
        "hand": {
            "side": hand.get("side", "right"),
            "pose": [float(x) for x in hand.get("pose", [0.0] * 48)],
            "betas": [float(x) for x in hand.get("betas", [0.0] * 10)],
            "trans": [float(x) for x in hand.get("trans", [0.0] * 3)],
        },
        "obj": {"id": object_id, "q_wxyz": [float(x) for x in q_wxyz],
                "t": [float(x) for x in t]},
    }


class TochClient:
    """Publishes frames to `toch refine` and receives what it publishes."""

    def __init__(self, frames="tcp://127.0.0.1:5555", refined="tcp://127.0.0.1:5556",
                 bind_frames=True, bind_refined=False, context=None):
        self.context = context or zmq.Context.instance()
        self.pub = self.context.socket(zmq.PUB)
        self.pub.setsockopt(zmq.LINGER, 0)
        self.sub = self.context.socket(zmq.SUB)
        self.sub.setsockopt(zmq.LINGER, 0)
        for topic in (b"refined", b"stats"):
            self.sub.setsockopt(zmq.SUBSCRIBE, topic)
        (self.pub.bind if bind_frames else self.pub.connect)(frames)
        (self.sub.bind if bind_refined else self.sub.connect)(refined)
        self.frames_endpoint = self.pub.getsockopt_string(zmq.LAST_ENDPOINT)
        self.refined_endpoint = self.sub.getsockopt_string(zmq.LAST_ENDPOINT)

    def register_object(self, object_id, vertices, faces):
        """Registers a mesh (metres, in the object's frame) in-band; toch repairs a scan's few
        defects (reversed faces, small holes, duplicated faces) and refuses a sheet."""
        payload = {"v": VERSION, "id": object_id,
                   "verts": [float(x) for row in vertices for x in row],
                   "faces": [int(i) for row in faces for i in row]}
        self.pub.send_multipart([b"object", msgpack.packb(payload, use_bin_type=True)])

    def send_frame(self, stream, seq, t_ns, hand, object_id, q_wxyz=(1, 0, 0, 0), t=(0, 0, 0)):
        payload = frame_message(stream, seq, t_ns, hand, object_id, q_wxyz, t)
        self.pub.send_multipart([b"frame", msgpack.packb(payload, use_bin_type=True)])

    def receive(self, timeout_ms=100):
        """The next (topic, payload dict), or None when nothing arrived in time."""
        if not self.sub.poll(timeout_ms):
            return None
        topic, payload = self.sub.recv_multipart()
        return topic.decode(), msgpack.unpackb(payload, raw=False)

    def close(self):
        self.pub.close()
        self.sub.close()


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("frames_jsonl", help="one frame per line, as in the module docstring")
    parser.add_argument("--frames", default="tcp://127.0.0.1:5555", help="endpoint to bind")
    parser.add_argument("--refined", default="tcp://127.0.0.1:5556", help="endpoint to connect")
    parser.add_argument("--fps", type=float, default=30.0, help="publishing rate")
    args = parser.parse_args(argv)
    client = TochClient(args.frames, args.refined)
    time.sleep(0.5)  # let toch refine connect before the first frame (ZeroMQ's slow joiner)
    with open(args.frames_jsonl) as stream:
        for line in stream:
            f = json.loads(line)
            client.send_frame(f["stream"], f["seq"], f["t_ns"], f["hand"], f["obj"]["id"],
                              f["obj"]["q_wxyz"], f["obj"]["t"])
            reply = client.receive(timeout_ms=int(1000 / args.fps))
            if reply:
                print(json.dumps({"topic": reply[0], **reply[1]}))
    client.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
