"""Benchmark: server-side latency from a slider event to the mesh update being sent (draft resolution).

Run: python tests/bench/bench_server.py [--events 200] [--interval 0.05] [--others 10 --hz 50]
An in-process websocket client moves the "Proximal length" slider like a drag; for every event the
tab records when the change was received and when the rebuilt mesh was queued and flushed to the
client, and the script prints p50 and p95 of that interval (target p95 <= 100 ms), plus the
latency the client saw (event sent -> vertices arrived).

With --others N, N more tabs (in a child process, so their decoding does not share this process's
interpreter) drag the same slider at --hz events per second, open loop, for as long as the measured
client runs; the figure to watch is the measured client's p95 (target <= 250 ms for 10 others).
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import msgspec.msgpack  # noqa: E402
import viser  # noqa: E402
import websockets  # noqa: E402
from viser_client import CAMERA, HeadlessClient, decode_server_frame  # noqa: E402

from studio.design import FIELD_SPECS
from studio.server.app import StudioApp  # noqa: E402
from studio.server.panels import panel_label

NODE = "/gripper/finger_0_proximal"
SLIDER = panel_label(FIELD_SPECS["proximal_length_mm"])


async def _hammer_one(port: int, token: str | None, hz: float, stop_at: float, ready: object) -> int:
    """One tab dragging the slider at `hz`, open loop; reads (and drops) everything the server sends."""
    uri = f"ws://127.0.0.1:{port}/" + (f"?token={token}" if token else "")
    async with websockets.connect(uri, subprotocols=[f"viser-v{viser.__version__}"], max_size=None) as ws:
        await ws.send(msgspec.msgpack.encode(CAMERA))
        slider = None
        while slider is None:
            for m in decode_server_frame(await ws.recv()):
                if isinstance(m.get("props"), dict) and m["props"].get("label") == SLIDER:
                    slider = m["uuid"]
        ready.release()  # type: ignore[attr-defined]

        async def drain() -> None:
            async for _ in ws:
                pass

        reader = asyncio.create_task(drain())
        sent = 0
        loop = asyncio.get_running_loop()
        while loop.time() < stop_at:
            value = 45.0 + (sent % 300) * 0.1
            await ws.send(msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": slider,
                                                  "updates": {"value": value}}))
            sent += 1
            await asyncio.sleep(1.0 / hz)
        reader.cancel()
        return sent


def _hammer(port: int, token: str | None, count: int, hz: float, seconds: float, ready: object) -> None:
    async def run() -> None:
        stop_at = asyncio.get_running_loop().time() + seconds
        await asyncio.gather(*(_hammer_one(port, token, hz, stop_at, ready) for _ in range(count)))

    asyncio.run(run())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--events", type=int, default=200)
    ap.add_argument("--interval", type=float, default=0.05, help="seconds between slider events (a drag)")
    ap.add_argument("--others", type=int, default=0, help="more tabs dragging the slider meanwhile")
    ap.add_argument("--hz", type=float, default=50.0, help="slider events per second of each other tab")
    ap.add_argument("--parallel-jobs", type=int, default=None,
                    help="StudioApp(parallel_jobs=...): interactive jobs of all tabs at once")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as designs:
        app = StudioApp(port=0, designs_dir=designs, parallel_jobs=args.parallel_jobs)
        client = HeadlessClient(app.port, token=app.token)
        others = None
        try:
            tab = app.wait_for_tabs(1)[0]
            tab.worker.wait_idle()
            uuid = client.gui(SLIDER)["uuid"]
            if args.others:
                spawn = multiprocessing.get_context("spawn")  # no fork of a process running viser's threads
                ready = spawn.Semaphore(0)
                seconds = 3600.0  # until terminated below
                others = spawn.Process(target=_hammer, args=(app.port, app.token, args.others, args.hz,
                                                                        seconds, ready), daemon=True)
                others.start()
                for _ in range(args.others):
                    if not ready.acquire(timeout=120):
                        raise SystemExit("the other tabs did not connect")
                # their first build (print resolution, readout) must be over: measure the steady drag
                t_wait = time.perf_counter()
                while sum(t.stats.draft_rebuilds > 0 for t in app.tabs.values()) < args.others:
                    if time.perf_counter() - t_wait > 600:
                        raise SystemExit("the other tabs did not start rebuilding within 600 s")
                    time.sleep(0.1)
            rebuilds_before = sum(t.stats.draft_rebuilds for t in app.tabs.values())
            t_start = time.perf_counter()
            values = 45.0 + (np.arange(args.events) % 300) * 0.1
            round_trip, missed = [], 0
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
                round_trip.append(got - t0 if got is not None else deadline - t0)
                missed += got is None
                time.sleep(max(0.0, args.interval - (time.perf_counter() - t0)))
            rebuild_hz = (sum(t.stats.draft_rebuilds for t in app.tabs.values()) - rebuilds_before) / (
                time.perf_counter() - t_start)
            if others is not None:
                others.terminate()
            tab.worker.wait_idle()
            server = np.array([b - a for a, b in tab.stats.latencies[-args.events:]]) * 1000
            rt = np.array(round_trip) * 1000
            if not len(server) or not len(rt):
                raise SystemExit("no mesh update was seen: the studio did not rebuild")
            print(f"slider events: {args.events}, every {args.interval * 1000:.0f} ms, draft resolution; "
                  f"{args.others} other tab(s) dragging at {args.hz:g} Hz; {app.config.gate.slots} parallel job(s); "
                  f"all tabs together rebuilt {rebuild_hz:.1f} times a second")
            print(f"server-side event -> mesh update sent: p50 {np.percentile(server, 50):.1f} ms, "
                  f"p95 {np.percentile(server, 95):.1f} ms, max {server.max():.1f} ms (n={len(server)})")
            print(f"client-seen event sent -> vertices received: p50 {np.percentile(rt, 50):.1f} ms, "
                  f"p95 {np.percentile(rt, 95):.1f} ms (n={len(rt)}, {missed} not within 5 s, counted as 5 s)")
        finally:
            if others is not None and others.is_alive():
                others.terminate()
            client.close()
            app.stop()


if __name__ == "__main__":
    main()
