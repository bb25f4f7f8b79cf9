"""`studio serve`: run the browser studio (viser) until Ctrl+C; loopback and offline by default."""

from __future__ import annotations

import argparse
import time

from studio.design import load_design
from studio.server import LIGHTING


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="run the studio in the browser",
                       description="Serve the Gripper Studio on a local port. Every browser tab gets its "
                       "own session; designs autosave to the designs folder.")
    p.add_argument("--design", metavar="FILE", help="design file every new tab starts from (.toml/.json)")
    p.add_argument("--host", default="127.0.0.1", help="interface to bind (default: 127.0.0.1, this machine "
                   "only; 0.0.0.0 exposes the studio to the network)")
    p.add_argument("--port", type=int, default=8080, help="port (default 8080; the next free one if taken)")
    p.add_argument("--designs-dir", metavar="DIR", help="where designs autosave and are saved by name "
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
    p.set_defaults(handler=_serve)


def _serve(args: argparse.Namespace) -> int:
    design = load_design(args.design) if args.design else None
    from studio.server.app import StudioApp  # viser only when serving

    app = StudioApp(host=args.host, port=args.port, designs_dir=args.designs_dir, design=design,
                    lighting=args.lighting, token=not args.no_token, allowed_hosts=tuple(args.allow_host))
    print(f"Gripper Studio: {app.url}  (designs in {app.store.directory}; Ctrl+C to stop)", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    return 0
