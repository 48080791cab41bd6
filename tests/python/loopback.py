"""Runs `toch refine` as a separate process over loopback ZeroMQ, as a user's tracker meets it:
`toch replay` publishes a recording, two `toch record`s capture the tracked frames and the
refined stream."""

import os
import signal
import socket
import subprocess

import msgpack

import helpers

TOCH = os.environ.get("TOCH_BIN", os.path.join(helpers.REPO, "build", "apps", "toch"))
LIVE = os.path.join(helpers.REPO, "configs", "live.yaml")
WEIGHTS = os.path.join(helpers.REPO, "models", "streaming", "weights.pt")
TIMEOUT_S = 300
JOIN_WAIT_MS = 1500     # the replayer waits this long for its subscribers' connections
IDLE_EXIT_S = 20        # toch refine exits this long after its last message (or its start: on a
                        # loaded host the recorders and the replayer take seconds to start)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def read_records(path, magic):
    """The (kind, msgpack payload) records of a .tochrec or .tochcap file whose magic is `magic`
    (docs/RECORDING.md: a u32 length, a u8 kind, a u32 CRC, the payload), parsed independently of
    the C++."""
    with open(path, "rb") as stream:
        data = stream.read()
    assert data[:8] == magic, data[:8]
    offset, out = 8, []
    while offset < len(data):
        length = int.from_bytes(data[offset:offset + 4], "little")
        kind = data[offset + 4:offset + 5]
        payload = data[offset + 9:offset + 9 + length]
        assert len(payload) == length, "cut record at %d" % offset
        offset += 9 + length
        out.append((kind, msgpack.unpackb(payload, raw=False)))
    return out


def read_capture(path):
    """The messages of a .tochcap file."""
    return [payload for kind, payload in read_records(path, b"TOCHCAP\n") if kind == b"M"]


def read_recording(path):
    """(header, clean frames, noisy frames) of a .tochrec file."""
    header, streams = None, {b"C": [], b"N": []}
    for kind, payload in read_records(path, b"TOCHREC\n"):
        if kind == b"H":
            header = payload
        elif kind in streams:
            streams[kind].append(payload)
    return header, streams[b"C"], streams[b"N"]


def live_config(tmp, frames, refined, weights=WEIGHTS):
    """configs/live.yaml on these endpoints, with a fit CPU-time guard that never binds (the work
    budget stays) and every frame answered in order (queue `all`), so that the refined stream
    depends only on its input."""
    with open(LIVE) as stream:
        text = stream.read()
    for old, new in (("endpoint: tcp://127.0.0.1:5555", "endpoint: " + frames),
                     ("endpoint: tcp://127.0.0.1:5556", "endpoint: " + refined),
                     ("streaming: models/streaming/weights.pt", "streaming: " + weights),
                     ("time_budget_ms: 25.0", "time_budget_ms: 60000.0"),
                     ("\n  queue: latest\n", "\n  queue: all\n")):
        assert old in text, old
        text = text.replace(old, new, 1)
    path = os.path.join(tmp, "live-%d.yaml" % free_port())
    with open(path, "w") as out:
        out.write(text)
    return path


def run_through_refine(test, tmp, source, name, objects, extra_args=(), weights=WEIGHTS):
    """Replays `source` into a fresh `toch refine` (with `extra_args`); returns the captured
    frames and refined messages. `test` is the unittest.TestCase that asserts."""
    frames_ep = "tcp://127.0.0.1:%d" % free_port()
    refined_ep = "tcp://127.0.0.1:%d" % free_port()
    refine = subprocess.Popen(
        [TOCH, "refine", "--config", live_config(tmp, frames_ep, refined_ep, weights),
         "--idle-exit-s", str(IDLE_EXIT_S)] + ["--object=" + o for o in objects]
        + list(extra_args), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    # Wait until the service has opened its sockets (it loads the model first), so that its
    # connection is what the replayer's wait covers.
    ready_lines = []
    while not any("toch refine: frames from" in line for line in ready_lines):
        line = refine.stdout.readline()
        test.assertTrue(line, "toch refine exited before it was ready: %s" % ready_lines)
        ready_lines.append(line)
    captures = {"frames": os.path.join(tmp, name + "-frames.tochcap"),
                "refined": os.path.join(tmp, name + "-refined.tochcap")}
    recorders = [
        subprocess.Popen([TOCH, "record", "--sub", frames_ep, "--out", captures["frames"],
                          "--topics", "frame"], stdout=subprocess.PIPE, text=True),
        subprocess.Popen([TOCH, "record", "--sub", refined_ep, "--out", captures["refined"],
                          "--topics", "refined"], stdout=subprocess.PIPE, text=True)]
    try:
        for recorder in recorders:  # each logs its start just before it opens its socket
            test.assertIn("toch record:", recorder.stdout.readline())
        replay = subprocess.run(
            [TOCH, "replay", source, "--pub", frames_ep, "--speed", "2",
             "--wait-ms", str(JOIN_WAIT_MS)], capture_output=True, text=True,
            timeout=TIMEOUT_S)
        test.assertEqual(replay.returncode, 0, replay.stderr)
        test.assertRegex(replay.stdout, r"replay: sent \d+ messages; send time after due")
        log, _ = refine.communicate(timeout=TIMEOUT_S)
        test.assertEqual(refine.returncode, 0, "".join(ready_lines) + log)
    finally:
        for recorder in recorders:
            recorder.send_signal(signal.SIGTERM)
        for recorder in recorders:
            out, _ = recorder.communicate(timeout=TIMEOUT_S)
            test.assertEqual(recorder.returncode, 0, out)
            test.assertIn("record: ", out)
        if refine.poll() is None:
            refine.kill()
    return read_capture(captures["frames"]), read_capture(captures["refined"])
