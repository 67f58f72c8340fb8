"""A cluster worker's render process: ``python -m addon.comparison.render_process``.

bpy cannot be used from a Dask worker's task threads (opening a .blend there crashes Blender), so
each worker drives one child process that imports bpy once and renders the jobs it is sent, one
at a time, in its main thread. Jobs come in on stdin and results go out on what was stdout;
Blender's own log goes to stderr, which the worker points at its stdout (where a sequential
run's log goes). The child quits when its worker goes, even mid-render.
"""

import os
import signal
import sys
import threading
import time

from . import pipe


def quit_when_orphaned(parent):
    """End this process at once when its parent (the worker) is gone, even mid-render."""
    while True:
        if os.getppid() != parent:
            os._exit(3)
        time.sleep(0.5)


def serve():
    replies = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    threading.Thread(target=quit_when_orphaned, args=(os.getppid(),), daemon=True).start()
    # Only now, with stdout pointed at the log, may bpy load: whatever it prints must not reach the replies.
    import bpy

    import addon
    from .render_step import render_job

    addon.register()
    pipe.send(replies, {"blender": bpy.app.version_string})
    while True:
        try:
            job = pipe.receive(sys.stdin.buffer)
        except EOFError:
            break
        pipe.send(replies, render_job(job))
    addon.unregister()  # the bpy 4.2 module crashes at exit while add-on classes are registered
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    serve()
