#!/usr/bin/python3
"""Load on `toch refine` over loopback, measured by the client: latency, drops and memory.

Starts `toch refine` on the shipped configs/live.yaml (its endpoints moved to free loopback ports,
its queue policy chosen here), then publishes STREAMS streams of a hand hovering over a box, each
at RATE Hz for DURATION seconds, on a fixed schedule. A frame's latency runs from its *intended*
send time (so that a late send is not hidden: coordinated omission) to the receipt of its refined
frame. Frames never answered are drops. The service's resident memory is sampled once a second.

    /usr/bin/python3 bench/service_load.py --streams 4 --rate 30 --duration 30 --queue latest
    /usr/bin/python3 bench/service_load.py --streams 4 --rate 30 --duration 60 --queue all \\
        --json soak.json

Run it from the repository root, after `scripts/build`.
"""

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, "clients"))
from toch_client import TochClient  # noqa: E402

TOCH = os.environ.get("TOCH_BIN", os.path.join(REPO, "build", "apps", "toch"))
BOX_VERTICES = [[sx * 0.03, sy * 0.03, sz * 0.03] for sz in (-1, 1) for sy in (-1, 1)
                for sx in (-1, 1)]
BOX_FACES = [[0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5], [0, 1, 5], [0, 5, 4],
             [2, 6, 7], [2, 7, 3], [0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6]]


def hand(t, side):
    """A hand hovering over the box, closing and opening slowly, moving 1 mm a frame."""
    pose = [0.0] * 48
    for joint in range(1, 16):
        pose[3 * joint + 2] = 0.3 + 0.2 * ((t // 30) % 2)
    return {"side": side, "pose": pose, "betas": [0.0] * 10,
            "trans": [0.09 if side == "right" else -0.09, 0.045 + 0.001 * (t % 20), 0.0]}


def sphere(n_lat, n_lon, radius=0.05):
    """A closed UV sphere: (n_lat - 1) * n_lon + 2 vertices, 2 * n_lon * (n_lat - 1) faces."""
    import math
    vertices = [[0.0, 0.0, radius]]
    for i in range(1, n_lat):
        theta = math.pi * i / n_lat
        for j in range(n_lon):
            phi = 2 * math.pi * j / n_lon
            vertices.append([radius * math.sin(theta) * math.cos(phi),
                             radius * math.sin(theta) * math.sin(phi), radius * math.cos(theta)])
    vertices.append([0.0, 0.0, -radius])
    south = len(vertices) - 1
    ring = lambda i, j: 1 + (i - 1) * n_lon + j % n_lon  # noqa: E731
    faces = [[0, ring(1, j), ring(1, j + 1)] for j in range(n_lon)]
    for i in range(1, n_lat - 1):
        for j in range(n_lon):
            faces.append([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)])
            faces.append([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)])
    faces += [[south, ring(n_lat - 1, j + 1), ring(n_lat - 1, j)] for j in range(n_lon)]
    return vertices, faces


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rss_mib(pid):
    with open("/proc/%d/status" % pid) as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def percentile(sorted_values, q):
    if not sorted_values:
        return float("nan")
    return sorted_values[int(q * (len(sorted_values) - 1))]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--streams", type=int, default=4, help="concurrent streams")
    parser.add_argument("--rate", type=float, default=30.0, help="frames per second per stream")
    parser.add_argument("--duration", type=float, default=30.0, help="seconds of load")
    parser.add_argument("--queue", choices=("latest", "all"), default="latest",
                        help="the service's queue policy")
    parser.add_argument("--workers", type=int, default=0, help="service.workers (0: per core)")
    parser.add_argument("--warmup", type=float, default=5.0,
                        help="seconds after which the memory is taken as warm")
    parser.add_argument("--mesh-at", type=float, default=0.0,
                        help="register a large mesh in-band this many seconds into the load, and "
                             "report the latency while it is prepared (0: none)")
    parser.add_argument("--mesh-lat", type=int, default=500,
                        help="the large mesh's rings: a UV sphere of about 2 * lat * 1000 faces")
    parser.add_argument("--json", help="write the figures here too")
    args = parser.parse_args(argv)

    tmp = tempfile.TemporaryDirectory()
    client = TochClient("tcp://127.0.0.1:%d" % free_port(), "tcp://127.0.0.1:%d" % free_port(),
                        bind_frames=True, bind_refined=True)
    with open(os.path.join(REPO, "configs", "live.yaml")) as live:
        text = live.read()
    for old, new in (("endpoint: tcp://127.0.0.1:5555", "endpoint: " + client.frames_endpoint),
                     ("endpoint: tcp://127.0.0.1:5556", "endpoint: " + client.refined_endpoint),
                     ("\n  queue: latest\n", "\n  queue: %s\n" % args.queue),
                     ("\n  workers: 0\n", "\n  workers: %d\n" % args.workers)):
        assert old in text, old
        text = text.replace(old, new, 1)
    # The client binds both ends, so the service connects its output too.
    head, output = text.split("\noutput:\n", 1)
    assert "  bind: true\n" in output
    text = head + "\noutput:\n" + output.replace("  bind: true\n", "  bind: false\n", 1)
    config = os.path.join(tmp.name, "live.yaml")
    with open(config, "w") as out:
        out.write(text)
    service = subprocess.Popen([TOCH, "refine", "--config", config], cwd=REPO,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        ready = client.wait_ready(60)
        client.register_object("box", BOX_VERTICES, BOX_FACES)
        time.sleep(0.5)
        streams = ["cam%d/%s" % (i // 2, "right" if i % 2 == 0 else "left")
                   for i in range(args.streams)]
        period = 1.0 / args.rate
        total = int(args.duration * args.rate)
        intended, intended_at, timeline = {}, {}, []
        latencies, rss, dropped_by_service = [], [], 0
        big_mesh = sphere(args.mesh_lat, 1000) if args.mesh_at > 0 else None
        mesh_sent_at = None
        start = time.monotonic() + 0.1
        next_rss = start
        sent = 0
        for t in range(total):
            for k, stream in enumerate(streams):
                # Streams are spread over the period, as independent trackers would be.
                due = start + t * period + k * period / len(streams)
                while True:
                    now = time.monotonic()
                    if now >= due:
                        break
                    reply = client.receive(timeout_ms=max(0, int((due - now) * 1000)))
                    if reply:
                        arrived = time.monotonic()
                        topic, message = reply
                        if topic == "refined":
                            key = (message["stream"], message["seq"])
                            if key in intended:
                                latencies.append(arrived - intended.pop(key))
                                timeline.append((intended_at[key] - start, latencies[-1]))
                        elif topic == "stats":
                            dropped_by_service += sum(message.get("dropped", {}).values())
                    if time.monotonic() >= next_rss:
                        rss.append((time.monotonic() - start, rss_mib(service.pid)))
                        next_rss += 1.0
                if big_mesh and mesh_sent_at is None and due - start >= args.mesh_at:
                    client.register_object("big", *big_mesh)
                    mesh_sent_at = time.monotonic() - start
                side = "right" if stream.endswith("right") else "left"
                client.send_frame(stream, t, int(t * period * 1e9), hand(t, side), "box")
                intended[(stream, t)] = due
                intended_at[(stream, t)] = due
                sent += 1
        drain_until = time.monotonic() + 3.0
        while time.monotonic() < drain_until and intended:
            reply = client.receive(timeout_ms=100)
            if reply and reply[0] == "refined":
                key = (reply[1]["stream"], reply[1]["seq"])
                if key in intended:
                    latencies.append(time.monotonic() - intended.pop(key))
            elif reply and reply[0] == "stats":
                dropped_by_service += sum(reply[1].get("dropped", {}).values())
        rss.append((time.monotonic() - start, rss_mib(service.pid)))
    finally:
        service.terminate()
        service.wait(timeout=30)
        client.close()

    latencies.sort()
    warm = [m for s, m in rss if s >= args.warmup]
    figures = {
        "streams": args.streams, "rate_hz": args.rate, "duration_s": args.duration,
        "queue": args.queue, "workers": ready["workers"], "sent": sent,
        "answered": len(latencies), "unanswered": len(intended),
        "dropped_by_service": dropped_by_service,
        "p50_ms": 1e3 * percentile(latencies, 0.5), "p90_ms": 1e3 * percentile(latencies, 0.9),
        "p99_ms": 1e3 * percentile(latencies, 0.99),
        "p999_ms": 1e3 * percentile(latencies, 0.999),
        "max_ms": 1e3 * (latencies[-1] if latencies else float("nan")),
        "rss_warm_mib": warm[0] if warm else float("nan"),
        "rss_end_mib": rss[-1][1] if rss else float("nan"),
        "rss_max_mib": max(m for _, m in rss) if rss else float("nan"),
    }
    if mesh_sent_at is not None:
        during = sorted(l for at, l in timeline if mesh_sent_at <= at <= mesh_sent_at + 5.0)
        figures["mesh_faces"] = len(big_mesh[1])
        figures["mesh_sent_at_s"] = mesh_sent_at
        figures["p99_ms_within_5s_of_the_mesh"] = 1e3 * percentile(during, 0.99)
        figures["max_ms_within_5s_of_the_mesh"] = 1e3 * (during[-1] if during else float("nan"))
    if warm:
        figures["rss_growth_after_warmup_pct"] = 100.0 * (max(warm) - warm[0]) / warm[0]
    print(json.dumps(figures, indent=2))
    if args.json:
        with open(args.json, "w") as out:
            json.dump(figures, out, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
