"""`toch refine` against hostile and odd input, over real loopback sockets.

Each case sends its messages mixed 1:1 with valid frames of one stream. In each, every valid
frame is answered, the rejection is counted by reason in `stats`, and the service keeps running.
"""

import subprocess
import tempfile
import time
import unittest

import msgpack
import zmq

from service_process import FRAME_NS, TOCH, ServiceProcess, confirm_object, hand, rss_kib

VALID = "cam0/right"


def packed(message):
    return msgpack.packb(message, use_bin_type=True)


def frame(n, **changes):
    """Valid frame `n` of another stream, then changed."""
    message = {"v": 1, "stream": "hostile", "seq": n, "t_ns": n * FRAME_NS, "hand": hand(n),
               "obj": {"id": "box", "q_wxyz": [1, 0, 0, 0], "t": [0, 0, 0]}}
    message.update(changes)
    return message


class ServiceRobustnessTest(unittest.TestCase):
    def start(self, service="queue: all"):
        """Starts `toch refine` with the `service:` keys `service` (by default every frame is
        answered in order, so that each valid frame's answer can be checked)."""
        tmp = tempfile.TemporaryDirectory()
        self.addCleanup(tmp.cleanup)
        self.service = ServiceProcess(tmp.name, "service: {%s}\n" % service)
        self.addCleanup(self.service.close)
        self.service.start()
        self.service.register_box()
        return self.service

    def mix(self, hostile, first_seq=0):
        """Sends valid frame i, then hostile[i], for every i; returns once every valid frame is
        answered (a failure otherwise)."""
        s = self.service
        for i, send_hostile in enumerate(hostile):
            s.send(VALID, first_seq + i)
            send_hostile()
        last = first_seq + len(hostile) - 1
        self.assertTrue(s.pump(lambda: last in s.answered(VALID)),
                        "answered %s" % s.answered(VALID))
        self.assertEqual([q for q in s.answered(VALID) if q >= first_seq],
                         list(range(first_seq, last + 1)))
        self.assertIsNone(s.process.poll(), "the service exited")

    def test_malformed_truncated_wrong_and_non_finite_payloads_are_counted_by_reason(self):
        s = self.start()
        good = packed(frame(1))
        nan_hand = hand(1)
        nan_hand["trans"] = [float("nan"), 0.0, 0.0]
        inf_hand = hand(1)
        inf_hand["pose"][5] = float("inf")
        payloads = [b"\xc1not msgpack", good[:len(good) // 2], packed(frame(1, v=2)),
                    packed(frame(1, seq="one")), packed(frame(1, hand=dict(hand(1), pose=[0.0]))),
                    packed(frame(1, hand=nan_hand)), packed(frame(1, hand=inf_hand)),
                    packed([1, 2, 3])]
        self.mix([lambda p=p: s.client.pub.send_multipart([b"frame", p]) for p in payloads])
        expected = {"malformed": 2, "bad_version": 1, "wrong_type": 2, "wrong_length": 1,
                    "non_finite": 2}
        self.assertTrue(s.pump(lambda: all(s.counted("rejected")[r] >= n
                                           for r, n in expected.items())),
                        s.counted("rejected"))
        self.assertEqual(dict(s.counted("rejected")), expected)

    def test_messages_of_the_wrong_shape_or_topic_are_counted_by_the_socket(self):
        s = self.start()
        good = packed(frame(1))
        hostile = [lambda: s.client.pub.send(b"frame"),                       # one part
                   lambda: s.client.pub.send_multipart([b"frame", good, b"x"]),  # three parts
                   lambda: s.client.pub.send_multipart([b"frame", b""]),      # empty payload
                   lambda: s.client.pub.send_multipart([b"frames", good]),    # a longer topic
                   lambda: s.client.pub.send_multipart([b"objects", good])]
        self.mix(hostile)
        self.assertTrue(s.pump(lambda: s.stats and s.stats[-1]["socket"]["other_topic"] >= 2))
        socket = s.stats[-1]["socket"]
        self.assertEqual(socket["malformed"], 2)
        self.assertEqual(socket["other_topic"], 2)
        self.assertTrue(s.wait_counted("rejected", "malformed", 1))  # the empty payload

    def test_an_8_mib_frame_is_answered_and_one_over_the_limit_drops_only_its_link(self):
        s = self.start("queue: all, max_message_mib: 16")
        big = frame(1, stream="big", padding=b"\0" * (8 << 20))  # an unknown key, ignored
        self.mix([lambda: s.client.pub.send_multipart([b"frame", packed(big)])])
        self.assertTrue(s.pump(lambda: s.answered("big") == [1]))
        # 20 MiB is over the limit: ZeroMQ closes the link, and it comes back by itself.
        s.client.pub.send_multipart([b"frame", packed(frame(2, padding=b"\0" * (20 << 20)))])
        deadline = time.monotonic() + 20
        seq = 100
        while time.monotonic() < deadline and seq not in s.answered(VALID):
            seq += 1
            s.send(VALID, seq)
            s.pump(lambda: seq in s.answered(VALID), timeout_s=0.5)
        self.assertIn(seq, s.answered(VALID), "the link never recovered")
        self.assertIsNone(s.process.poll())

    def test_many_stream_ids_cost_bounded_memory(self):
        s = self.start("queue: all, max_streams: 8, stream_idle_s: 0.5")
        self.mix([lambda i=i: s.send("id-%d" % i, 0) for i in range(16)])
        warm = rss_kib(s.process.pid)
        self.mix([lambda i=i: s.send("id-%d" % i, 0) for i in range(16, 400)], first_seq=16)
        grown_mib = (rss_kib(s.process.pid) - warm) / 1024
        self.assertLess(grown_mib, 40, "400 stream ids took %.1f MiB" % grown_mib)
        self.assertTrue(s.wait_counted("streams", "evicted", 1))
        self.assertGreater(s.counted("streams")["over_limit"], 0)
        limited = [m for m in s.refined if m["stream"].startswith("id-")]
        self.assertEqual(len(limited), 400)  # every one answered, in a window or echoed
        self.assertTrue(all(m["reason"] in ("stream_limit", "warmup") for m in limited))

    def test_a_repeated_seq_or_time_going_back_is_counted_and_the_stream_keeps_its_window(self):
        s = self.start()
        hostile = []
        for i in range(1, 9):
            def repeat(i=i):
                s.send(VALID, i, t=i)        # its seq again
            def back(i=i):
                s.send(VALID, 1000 + i, t=i - 1)   # a new seq, earlier in time
            hostile.append(repeat if i % 2 else back)
        self.mix(hostile, first_seq=1)
        self.assertTrue(s.wait_counted("rejected", "duplicate_seq", 4))
        self.assertTrue(s.wait_counted("rejected", "time_backwards", 4))
        statuses = [m["status"] for m in s.refined if m["stream"] == VALID]
        self.assertEqual(statuses[2:], ["refined"] * 6, statuses)  # one warm-up, no reset

    def test_a_burst_at_ten_times_the_rate_drops_the_stale_frames_and_answers_the_newest(self):
        s = self.start("queue: latest")
        sent = 0
        start = time.monotonic()
        while time.monotonic() - start < 2.0:     # 300 Hz for 2 s
            due = start + sent / 300.0
            time.sleep(max(0.0, due - time.monotonic()))
            s.send(VALID, sent)
            sent += 1
        burst_end = time.monotonic()
        last = sent - 1
        self.assertTrue(s.pump(lambda: last in s.answered(VALID)))
        self.assertLess(time.monotonic() - burst_end, 1.0, "the newest frame came back late")
        self.assertTrue(s.pump(lambda: len(s.answered(VALID)) +
                               s.counted("dropped")["superseded"] >= sent))
        self.assertEqual(len(s.answered(VALID)) + s.counted("dropped")["superseded"], sent)
        answered = s.answered(VALID)
        self.assertEqual(answered, sorted(answered))

    def test_the_tracker_and_the_service_may_each_restart_mid_stream(self):
        s = self.start()
        self.mix([lambda: None] * 6)
        # The tracker restarts: its socket closes and binds the same port again.
        endpoint = s.client.frames_endpoint
        s.client.pub.close(0)
        s.client.pub = s.client.context.socket(zmq.XPUB)
        s.client.pub.setsockopt(zmq.LINGER, 0)
        deadline = time.monotonic() + 10
        while True:  # ZeroMQ closes the old socket in the background: the port frees soon after
            try:
                s.client.pub.bind(endpoint)
                break
            except zmq.ZMQError:
                self.assertLess(time.monotonic(), deadline, "the port never freed")
                time.sleep(0.05)
        s.client.forget_subscriptions()
        s.client.wait_ready(30)
        self.mix([lambda: None] * 6, first_seq=6)
        # The service restarts: the client sees a new instance and registers the box again.
        code, _ = s.stop()
        self.assertEqual(code, 0)
        first = s.ready["instance"]
        s.refined.clear()
        s.start()
        self.assertNotEqual(s.ready["instance"], first)
        confirm_object(s.client, "box", keep=s._keep)  # registered again by the client itself
        self.mix([lambda: None] * 6, first_seq=12)
        statuses = [m["status"] for m in s.refined if m["stream"] == VALID]
        self.assertEqual(statuses[-1], "refined", statuses)  # the box is known again

    def test_a_signal_during_start_up_ends_the_service_cleanly(self):
        tmp = tempfile.TemporaryDirectory()
        self.addCleanup(tmp.cleanup)
        service = ServiceProcess(tmp.name)
        self.addCleanup(service.close)
        process = subprocess.Popen([TOCH, "refine", "--config", service.config],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        first = process.stdout.readline()
        self.assertIn("loading", first)
        process.terminate()  # while it loads the models
        log, _ = process.communicate(timeout=60)
        self.assertEqual(process.returncode, 0, first + log)
        self.assertNotIn("frames from", log)  # it stopped before serving


if __name__ == "__main__":
    unittest.main()
