"""pybullet's C-level "argv[0]=" line never reaches stdout, whichever threads connect at once."""

from __future__ import annotations

import subprocess
import sys
import textwrap


def test_worlds_made_on_several_threads_at_once_print_nothing_and_keep_stdout():
    # Before the lock, two threads saving and restoring fd 1 in turn let the line through, or left
    # stdout pointing at /dev/null for good (the final print was lost).
    code = textwrap.dedent("""
        import threading
        from studio.sim.world import World

        def connect():
            for _ in range(4):
                World()

        threads = [threading.Thread(target=connect) for _ in range(6)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        print("END", flush=True)
    """)
    for _ in range(3):
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
        assert proc.stdout == "END\n"
