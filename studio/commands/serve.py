"""`studio serve`: run the browser studio (viser) until Ctrl+C; loopback and offline by default."""

from __future__ import annotations

import argparse
import errno
import os
import socket
import time

from studio.cli import UsageError, output_path
from studio.design import load_design
from studio.errors import quote
from studio.files import prepare_output_dir
from studio.server import LIGHTING


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="run the studio in the browser",
                       description="Serve the Gripper Studio on a local port. Every browser tab gets its "
                       "own session; designs autosave to the designs folder.")
    p.add_argument("--design", metavar="FILE", help="design file every new tab starts from (.toml/.json)")
    p.add_argument("--host", default="127.0.0.1", help="interface to bind (default: 127.0.0.1, this machine "
                   "only; 0.0.0.0 exposes the studio to the network)")
    p.add_argument("--port", type=port_number, default=8080, help="port (default 8080; the next free one if taken)")
    p.add_argument("--designs-dir", type=output_path, metavar="DIR",
                   help="where designs autosave and are saved by name "
                   "(default: $GRIPPER_STUDIO_DESIGNS_DIR or ~/.local/share/gripper-studio/designs)")
    p.add_argument("--no-token", action="store_true",
                   help="serve without the access token in the printed URL (only on a loopback host; any "
                   "program of any user on this machine can then drive the studio)")
    p.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                   help="a host name the studio is reached by (checked against the Host header to stop DNS "
                   "rebinding); IP addresses, localhost and, beyond loopback, this machine's name always are")
    p.add_argument("--lighting", choices=LIGHTING, default="full",
                   help="full: environment map and shadows (default); simple: plain lights without shadows, "
                   "much faster where the browser renders in software (no GPU)")
    p.add_argument("--cad-processes", type=cad_processes, default=None, metavar="N",
                   help="worker processes that build the printed parts, so that several tabs' rebuilds use "
                   "every core (default: the cores, at most 2, or 0 on one core; 0: each tab builds on its "
                   "own thread)")
    p.add_argument("--study", metavar="DIR", default=None,
                   help="a finished `studio study fig13 --out DIR` folder the Study tab loads at start")
    p.set_defaults(handler=_serve)


def default_cad_processes() -> int:
    """The cores, at most 2; none on a one-core machine (there the pool's round trips would only cost)."""
    cores = os.cpu_count() or 1
    return 0 if cores < 2 else min(2, cores)


def cad_processes(text: str) -> int:
    """argparse type of --cad-processes: 0 (build in the tabs' threads) to 64."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{quote(text)} is not a whole number; allowed: 0 to 64") from None
    if not 0 <= n <= 64:
        raise argparse.ArgumentTypeError(f"{n} is out of range; allowed: 0 to 64")
    return n


def port_number(text: str) -> int:
    """argparse type of --port: a TCP port, 0 (any free one) to 65535."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{quote(text)} is not a port number; allowed: 0 to 65535") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} is out of range; allowed: 0 to 65535")
    return port


def check_bind(host: str, port: int) -> None:
    """Refuse, before the server starts, an address this machine cannot listen on.

    A port in use passes (the server moves to the next free one); an address of another machine,
    an unknown host name or a forbidden port is a UsageError with the system's reason.
    """
    try:
        infos = socket.getaddrinfo(host or None, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (socket.gaierror, UnicodeError) as exc:
        raise UsageError(f"--host {quote(host)}: cannot resolve it ({exc}); use 127.0.0.1 or an address "
                         "of this machine") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return
            raise UsageError(f"--host {quote(host)} --port {port}: cannot listen there: {exc.strerror}; use "
                             "127.0.0.1 or an address of this machine") from None


def _serve(args: argparse.Namespace) -> int:
    design = load_design(args.design) if args.design else None
    check_bind(args.host, args.port)
    from studio.session import default_designs_dir

    prepare_output_dir(args.designs_dir or default_designs_dir(), "designs folder")
    from studio.server.app import StudioApp  # viser only when serving

    app = StudioApp(host=args.host, port=args.port, designs_dir=args.designs_dir, design=design,
                    lighting=args.lighting, token=not args.no_token, allowed_hosts=tuple(args.allow_host),
                    cad_processes=default_cad_processes() if args.cad_processes is None else args.cad_processes,
                    study_dir=args.study)
    print(f"Gripper Studio: {app.url}  (designs in {app.store.directory}; Ctrl+C to stop)", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    return 0
