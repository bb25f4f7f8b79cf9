"""Benchmark: server-side latency from a slider event to the mesh update being sent (draft resolution).

Run: python tests/bench/bench_server.py [--events 200] [--interval 0.05]
An in-process websocket client moves the "Proximal length" slider like a drag; for every event the
tab records when the change was received and when the rebuilt mesh was queued and flushed to the
client, and the script prints p50 and p95 of that interval (target p95 <= 100 ms), plus the
latency the client saw (event sent -> vertices arrived).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from viser_client import HeadlessClient  # noqa: E402

from studio.server.app import StudioApp  # noqa: E402

NODE = "/gripper/finger_0_proximal"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--events", type=int, default=200)
    ap.add_argument("--interval", type=float, default=0.05, help="seconds between slider events (a drag)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as designs:
        app = StudioApp(port=0, designs_dir=designs)
        client = HeadlessClient(app.port, token=app.token)
        try:
            tab = app.wait_for_tabs(1)[0]
            tab.worker.wait_idle()
            uuid = client.gui("Proximal length [mm]")["uuid"]
            values = 45.0 + (np.arange(args.events) % 300) * 0.1
            round_trip = []
            for v in values:
                seen = len(client.messages)
                t0 = time.perf_counter()
                client.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": float(v)}})
                deadline = t0 + 5.0
                got = None
                while got is None and time.perf_counter() < deadline:
                    with client._lock:
                        for m, t in zip(client.messages[seen:], client.arrivals[seen:], strict=True):
                            if m.get("name") == NODE and (m["type"] == "MeshMessage" or (
                                    m["type"] == "SceneNodeUpdateMessage" and "vertices" in m["updates"])):
                                got = t
                                break
                    time.sleep(0.0005)
                if got is not None:
                    round_trip.append(got - t0)
                time.sleep(max(0.0, args.interval - (time.perf_counter() - t0)))
            tab.worker.wait_idle()
            server = np.array([b - a for a, b in tab.stats.latencies[-args.events:]]) * 1000
            rt = np.array(round_trip) * 1000
            if not len(server) or not len(rt):
                raise SystemExit("no mesh update was seen: the studio did not rebuild")
            print(f"slider events: {args.events}, every {args.interval * 1000:.0f} ms, draft resolution")
            print(f"server-side event -> mesh update sent: p50 {np.percentile(server, 50):.1f} ms, "
                  f"p95 {np.percentile(server, 95):.1f} ms, max {server.max():.1f} ms (n={len(server)})")
            print(f"client-seen event sent -> vertices received: p50 {np.percentile(rt, 50):.1f} ms, "
                  f"p95 {np.percentile(rt, 95):.1f} ms (n={len(rt)})")
        finally:
            client.close()
            app.stop()


if __name__ == "__main__":
    main()
