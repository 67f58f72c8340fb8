"""The comparison's renders on a Dask cluster: ``compare.py --workers N`` or ``--scheduler ADDRESS``.

Each variant is one task. A worker renders it in its render process (render_process.py: its own
bpy, Cycles threads set to the worker's share of its machine's cores) from copies of the scene and
the probe that it got through the cluster, and returns the EXR's bytes, the lamps' light list and
timings. The client alone writes them into --out and records the entry in results.json as each
task ends, so an interrupted run resumes as a sequential one does. A worker that dies mid-render
has its task made again on another by Dask (the scheduler reschedules a lost worker's tasks, up to
``distributed.scheduler.allowed-failures`` times); each variant is one task with one result,
recorded once. A failed render is recorded as in a sequential run.
"""

import dataclasses
import functools
import os
import secrets
import socket
import subprocess
import sys
import time

from .. import cluster
from ..core.light_list import write_json_atomically
from ..core.output_file import write_bytes_atomically
from . import pipe
from .model import new_entry, output_stem, probe_file, with_probe_file

RENDER_RETRIES = 1  # a render process that died (Blender crashed) is started again and the task tried once more
SAME_ENVIRONMENT = "start every worker and this client from one environment and checkout"


class RenderProcessDied(Exception):
    """The worker's render process ended in the middle of a job."""


class RenderProcess:
    """A worker's child process with its own bpy, rendering one job at a time (render_process.py)."""

    def __init__(self):
        path = os.environ.get("PYTHONPATH")
        environment = {**os.environ, "PYTHONPATH": os.pathsep.join([cluster.REPO_ROOT] + ([path] if path else []))}
        try:
            log = sys.stdout.fileno()  # Blender's log goes where a sequential run's goes
        except (AttributeError, OSError, ValueError):
            log = None
        self.process = subprocess.Popen([sys.executable, "-m", "addon.comparison.render_process"],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log,
                                        env=environment, cwd=cluster.REPO_ROOT)
        self.blender = self.receive()["blender"]

    def receive(self):
        try:
            return pipe.receive(self.process.stdout)
        except EOFError:
            raise RenderProcessDied(f"the render process ended (exit status {self.process.wait()})") from None

    def render(self, job):
        try:
            pipe.send(self.process.stdin, job)
        except OSError:
            raise RenderProcessDied(f"the render process ended (exit status {self.process.wait()})") from None
        return self.receive()


_render_process = None  # this worker's


def render_process():
    """This worker's render process, started (again) when there is none."""
    global _render_process
    if _render_process is None or _render_process.process.poll() is not None:
        _render_process = RenderProcess()
    return _render_process


@functools.cache
def worker_code_version():
    return cluster.code_version()


def worker_identity():
    """Runs on each worker when the run starts: its host, cores, code and Blender."""
    return {**cluster.worker_basics(), "blender": render_process().blender}


def render_task(job, scene_data, probe_data):
    """Runs on a worker: one variant rendered by this worker's render process from local copies of the
    scene and the probe; what render_step.render_job returns, and where and how it was made."""
    global _render_process
    import distributed

    start = time.perf_counter()
    variant = job["variant"]
    threads = job["threads"].get(socket.gethostname(), 0)
    where = {"worker": distributed.get_worker().address, "host": socket.gethostname(), "threads": threads}
    try:
        scene = cluster.local_copy(*job["scene"], scene_data)
        probe = with_probe_file(variant.probe, cluster.local_copy(*job["probe"], probe_data))
    except cluster.InputCacheError as error:  # a result, not an exception: one line, and not tried again
        return not_rendered(where, str(error))
    copied = time.perf_counter()
    process = render_process()
    found = {"blender": process.blender, "code": worker_code_version()}
    if found != job["expected"]:
        return not_rendered(where, f"this worker runs Blender {found['blender']} with add-on code {found['code']}, "
                                   f"the run Blender {job['expected']['blender']} with {job['expected']['code']}; "
                                   f"{SAME_ENVIRONMENT}")
    try:
        result = process.render({"variant": dataclasses.replace(variant, probe=probe), "probe": variant.probe,
                                 "settings": dataclasses.replace(job["settings"], scene=scene),
                                 "label": job["label"], "threads": threads})
    except RenderProcessDied:
        _render_process = None
        raise
    where.update(copy_seconds=round(copied - start, 3), process_seconds=round(result.pop("seconds"), 3),
                 task_seconds=round(time.perf_counter() - start, 3))
    return {**result, "cluster": where}


def not_rendered(where, failure):
    """render_task's result for a variant this worker cannot make."""
    return {"fields": {}, "exr": None, "lights": None, "cluster": where, "failure": failure}


def render_on_cluster(todo, settings, options, results, labels, progress, resolution, blender, stream):
    """Make the ``todo`` variants (with RenderSettings ``settings``) on the cluster of --workers or
    --scheduler, recording each in ``results`` and ``progress`` as it ends; ``blender`` is this
    client's Blender version, which every worker must run. ClusterError when the cluster cannot be used."""
    with cluster.connected(options.workers, options.scheduler) as client:
        found = cluster.identities(client, worker_identity)
        blender = cluster.require_one(found, "blender", "Blender", blender, SAME_ENVIRONMENT)
        code = cluster.require_one(found, "code", "add-on code", cluster.code_version(), SAME_ENVIRONMENT)
        threads = cluster.thread_shares(found)
        results.settings.update(blender=blender, cluster={"scheduler": options.scheduler or "local",
                                                         "workers": len(found), "threads": threads})
        shown = ", ".join(f"{count} on {host}" for host, count in threads.items())
        print(f"on {len(found)} Dask worker(s) ({options.scheduler or 'a local cluster'}) with Blender {blender}; "
              f"render threads per worker: {shown}", file=stream, flush=True)
        progress.parallel = len(found)
        inputs = cluster.Inputs(client)
        remaining = list(todo)

        def submit(variant):
            scene_name, scene_sha256, scene_data = inputs.use(settings.scene)
            probe_name, probe_sha256, probe_data = inputs.use(probe_file(variant.probe))
            job = {"variant": variant, "settings": settings, "label": labels[variant.probe],
                   "scene": (scene_name, scene_sha256), "probe": (probe_name, probe_sha256), "threads": threads,
                   "expected": {"blender": blender, "code": code}}
            stem = os.path.basename(output_stem(variant, labels[variant.probe]))
            key = f"render-{labels[variant.probe]}-{stem}-{secrets.token_hex(4)}"  # its name on a dashboard
            return client.submit(render_task, job, scene_data, probe_data, key=key, pure=False,
                                 retries=RENDER_RETRIES)

        def finished(variant, future):
            inputs.done(settings.scene)
            inputs.done(probe_file(variant.probe))
            entry = new_entry(variant, resolution)
            if future.status == "finished":
                start = time.perf_counter()
                result = future.result()
                fetched = time.perf_counter()
                failure = result["failure"] or store(options.out, result)
                result["cluster"].update(fetch_seconds=round(fetched - start, 3),
                                         store_seconds=round(time.perf_counter() - fetched, 3))
                entry.update(result["fields"] if failure is None else {}, error=failure, cluster=result["cluster"])
            else:  # the task itself failed: its workers died (KilledWorker), or the cluster went away
                error = future.exception()
                entry["error"] = f"{type(error).__name__}: {error}"
            results.record(entry)
            remaining.remove(variant)
            seconds = entry["render_seconds"] or (entry.get("cluster") or {}).get("task_seconds") or 0.0
            progress.report(len(todo) - len(remaining) - 1, variant, seconds, entry["error"], remaining)

        cluster.run_tasks(client, todo, submit, finished)


def store(out, result):
    """Write a finished render's light list and EXR into --out, each whole or not at all, in the order a
    sequential run writes them; why they could not be written (the render's failure, as there), or None."""
    fields = result["fields"]
    try:
        os.makedirs(os.path.dirname(os.path.join(out, fields["exr"])), exist_ok=True)
        if result["lights"] is not None:
            write_json_atomically(os.path.join(out, fields["lights"]), result["lights"])
        write_bytes_atomically(os.path.join(out, fields["exr"]), result["exr"])
    except OSError as error:
        return f"{type(error).__name__}: {error}"
    return None
