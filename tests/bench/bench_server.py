"""Benchmark: server-side latency from a slider event to the mesh update being sent (draft resolution).

Run: python tests/bench/bench_server.py [--events 200] [--interval 0.05] [--others 10 --hz 50]
An in-process websocket client moves the "Proximal length" slider like a hand drags it: an event
every --interval, whatever the server does. It prints p50 and p95 of the latency the client sees
(event sent -> the first mesh that shows that value or a later one; the mesh's value is read from
its length), and the server-side interval from the first event of a coalesced batch to its mesh
being flushed (target p95 <= 100 ms alone).

With --others N, N more tabs (in a child process, so their decoding does not share this process's
interpreter) drag the same slider at --hz events per second, open loop, for as long as the measured
client runs; the figure to watch is the measured client's p95 (target <= 250 ms for 10 others).
It also prints the CPU time the server's processes (this one and its CAD workers, not the other
tabs' process) spent per rebuild over the drag: on a shared machine, time taken by neighbours
moves the latencies but not that figure.
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing
import os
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
#: The jobs a tab runs once when it connects (its print-resolution meshes and the readout).
STARTUP_JOBS = ("settle", "identify")
SLIDER = panel_label(FIELD_SPECS["proximal_length_mm"])


async def _hammer_one(port: int, token: str | None, hz: float, stop_at: float, ready: object, k: int) -> int:
    """One tab dragging the slider at `hz`, open loop; reads (and drops) everything the server sends.

    Tab `k` drags through values of its own (offset by (k + 1) µm from the measured tab's and from
    each other's), so no tab's rebuild is ever served from a part another tab built.
    """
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
            value = 45.0 + (sent % 300) * 0.1 + (k + 1) * 0.001
            await ws.send(msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": slider,
                                                  "updates": {"value": value}}))
            sent += 1
            await asyncio.sleep(1.0 / hz)
        reader.cancel()
        return sent


def _hammer(port: int, token: str | None, count: int, hz: float, seconds: float, ready: object) -> None:
    async def run() -> None:
        stop_at = asyncio.get_running_loop().time() + seconds
        await asyncio.gather(*(_hammer_one(port, token, hz, stop_at, ready, k) for k in range(count)))

    asyncio.run(run())


def _mesh_length_mm(message: dict) -> float | None:
    """The proximal length a mesh update of NODE shows: its extent along the link, less a constant."""
    if message.get("name") != NODE:
        return None
    props = message.get("props") if message["type"] == "MeshMessage" else message.get("updates")
    if not isinstance(props, dict) or "vertices" not in props:
        return None
    v = np.asarray(props["vertices"], dtype=np.float32).reshape(-1, 3)
    return float(v[:, 0].max() - v[:, 0].min()) * 1000.0


def _drag_open_loop(client: HeadlessClient, uuid: str, events: int, interval: float, tab: object
                    ) -> tuple[list[float], int]:
    """Drag the slider as a hand does: event i at i * interval whatever the server does (open loop).

    An event's latency is the time until the first mesh that shows its value or a later one (the
    studio coalesces: an event overtaken by a later one before its rebuild is shown by that one).
    The mesh's value is read from its extent along the link, calibrated on the current mesh.
    """
    with client._lock:
        shown = [L for L in map(_mesh_length_mm, client.messages) if L is not None]
    offset = shown[-1] - tab.session.design.proximal_length_mm  # type: ignore[attr-defined]
    values = 45.0 + np.arange(events) % 300 * 0.1
    seen = len(client.messages)
    sent: list[float] = []
    t0 = time.perf_counter()
    for i, v in enumerate(values):
        time.sleep(max(0.0, t0 + i * interval - time.perf_counter()))
        sent.append(time.perf_counter())
        client.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": float(v)}})
    arrivals: list[tuple[float, float]] = []  # (when, value shown)
    deadline = time.perf_counter() + 10.0
    while time.perf_counter() < deadline:
        with client._lock:
            fresh = list(zip(client.messages[seen:], client.arrivals[seen:], strict=True))
            seen += len(fresh)
        arrivals += [(t, L - offset) for m, t in fresh if (L := _mesh_length_mm(m)) is not None]
        if arrivals and arrivals[-1][1] >= values[-1] - 0.03:
            break
        time.sleep(0.005)
    latencies, missed = [], 0
    for t_sent, v in zip(sent, values, strict=True):
        got = next((t for t, shown_v in arrivals if t >= t_sent and shown_v >= v - 0.03), None)
        latencies.append(got - t_sent if got is not None else 10.0)
        missed += got is None
    return latencies, missed


def _tree_cpu_s(root: int, skip: int | None) -> float:
    """CPU seconds (user + system) of process `root` and its descendants, less the subtree of `skip`
    (the other tabs' process): the server's own cost, which a busy neighbour's stolen time does not inflate."""
    stats: dict[int, tuple[int, float]] = {}
    tick = os.sysconf("SC_CLK_TCK")
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        stats[int(entry)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / tick)
    keep, todo = set(), [root]
    while todo:
        pid = todo.pop()
        if pid == skip or pid in keep:
            continue
        keep.add(pid)
        todo.extend(child for child, (ppid, _) in stats.items() if ppid == pid)
    return sum(stats[pid][1] for pid in keep if pid in stats)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--events", type=int, default=200)
    ap.add_argument("--interval", type=float, default=0.05, help="seconds between slider events (a drag)")
    ap.add_argument("--others", type=int, default=0, help="more tabs dragging the slider meanwhile")
    ap.add_argument("--hz", type=float, default=50.0, help="slider events per second of each other tab")
    ap.add_argument("--parallel-jobs", type=int, default=None,
                    help="StudioApp(parallel_jobs=...): interactive jobs of all tabs at once")
    ap.add_argument("--cad-processes", type=int, default=0,
                    help="StudioApp(cad_processes=...): processes that build the parts (0: the tabs' threads)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as designs:
        app = StudioApp(port=0, designs_dir=designs, parallel_jobs=args.parallel_jobs,
                        cad_processes=args.cad_processes)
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
                # their first build (print resolution, readout) must be over: measure the steady drag. A
                # tab's first slider event can overtake its first build, so a rebuild is not enough
                t_wait = time.perf_counter()
                while sum(t.stats.drag_rebuilds > 0 and not any(t.worker.is_busy(k) for k in STARTUP_JOBS)
                          for t in app.tabs.values()) < args.others:
                    if time.perf_counter() - t_wait > 600:
                        raise SystemExit("the other tabs did not start rebuilding within 600 s")
                    time.sleep(0.1)
            rebuilds_before = sum(t.stats.drag_rebuilds for t in app.tabs.values())
            live_before = sum(t.stats.live_rebuilds for t in app.tabs.values())
            skip = others.pid if others is not None else None
            cpu_before = _tree_cpu_s(os.getpid(), skip)
            own_before = time.process_time()
            t_start = time.perf_counter()
            rt, missed = _drag_open_loop(client, uuid, args.events, args.interval, tab)
            live = sum(t.stats.live_rebuilds for t in app.tabs.values()) - live_before  # before the total: <= it
            rebuilds = sum(t.stats.drag_rebuilds for t in app.tabs.values()) - rebuilds_before
            rebuild_hz = rebuilds / (time.perf_counter() - t_start)
            cpu_per_rebuild_ms = 1e3 * (_tree_cpu_s(os.getpid(), skip) - cpu_before) / max(rebuilds, 1)
            own_per_rebuild_ms = 1e3 * (time.process_time() - own_before) / max(rebuilds, 1)
            if others is not None:
                others.terminate()
            tab.worker.wait_idle()
            server = np.array([b - a for a, b in tab.stats.latencies[-args.events:]]) * 1000
            rt = np.array(rt) * 1000
            if not len(server) or not len(rt):
                raise SystemExit("no mesh update was seen: the studio did not rebuild")
            print(f"slider events: {args.events}, every {args.interval * 1000:.0f} ms; "
                  f"{args.others} other tab(s) dragging at {args.hz:g} Hz; {app.config.gate.slots} parallel job(s); "
                  f"{args.cad_processes} CAD process(es); "
                  f"all tabs together rebuilt {rebuild_hz:.1f} times a second, "
                  f"{cpu_per_rebuild_ms:.1f} ms of the server's CPU (its processes) per rebuild, "
                  f"{own_per_rebuild_ms:.1f} ms of it in the server's own process; "
                  f"{live} of {rebuilds} rebuilds at live resolution")
            print(f"server-side event -> mesh update sent: p50 {np.percentile(server, 50):.1f} ms, "
                  f"p95 {np.percentile(server, 95):.1f} ms, max {server.max():.1f} ms (n={len(server)})")
            print(f"client-seen event sent -> first mesh showing it (or a later value): "
                  f"p50 {np.percentile(rt, 50):.1f} ms, p95 {np.percentile(rt, 95):.1f} ms "
                  f"(n={len(rt)}, {missed} not within 10 s, counted as 10 s)")
        finally:
            if others is not None and others.is_alive():
                others.terminate()
            client.close()
            app.stop()


if __name__ == "__main__":
    main()
