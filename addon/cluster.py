"""Dask for the commands that spread their work over processes or machines (``compare.py --workers``
or ``--scheduler``, ``extract-many``): a local cluster or an existing one, one-line errors, the same
code on every worker, and the input files sent to each worker that needs them once.

Imported only for --workers and --scheduler: Blender's own Python may lack dask, and the sequential
paths never import it. No shared file system is assumed: a task gets its input files' bytes from
the cluster, and its results come back to the client, which alone writes into the output folder.
A worker keeps the files it got in its user's private input cache (``input_cache``), where a copy
is trusted for its content, never for its name or size: a render farm's folders are often shared.
"""

import contextlib
import hashlib
import importlib.util
import logging
import os
import secrets
import socket
import stat
import sys
import tempfile

from .arguments import positive_int
from .core.probe_file import file_sha256

ADDON_FOLDER = os.path.dirname(os.path.abspath(__file__))
REPO_ROOT = os.path.dirname(ADDON_FOLDER)
CACHE_NAME = "median-cut-lights"  # the input cache: <cache home>/median-cut-lights/inputs/<sha256>/<file name>
OWNERS_AND_MODES = hasattr(os, "getuid")  # Windows has neither to check; its profile folders are the user's
SET_CACHE_HOME = "set XDG_CACHE_HOME on that worker to a folder of its user's own"
WORKER_WAIT_SECONDS = 60  # how long an existing cluster may take to show its first worker
TASKS_PER_WORKER = 2  # submitted ahead of the results: every worker stays busy, the scheduler holds few inputs


class ClusterError(Exception):
    """The cluster cannot be used as asked; the message is the whole line shown to the user (exit 2)."""


class InputCacheError(ClusterError):
    """A worker cannot keep its input files where no other user can change them; one line naming the folder."""


log = logging.getLogger(__name__)
_verified = {}  # path in the input cache: its identity (os.lstat) when this process found it of its hash


def add_cluster_options(parser, task, tasks):
    """--workers N | --scheduler ADDRESS: the Dask cluster that does the work (docs/comparisons.md)."""
    cluster = parser.add_mutually_exclusive_group()
    cluster.add_argument("--workers", type=positive_int, metavar="N",
                         help=f"start a local Dask cluster of N worker processes, each making one {task} at a time "
                              f"with its share of the CPU cores (needs dask and distributed; default: the {tasks} "
                              "one after another in this process)")
    cluster.add_argument("--scheduler", metavar="ADDRESS",
                         help=f"make the {tasks} on the running Dask cluster whose scheduler is at ADDRESS, e.g. "
                              "tcp://farm:8786 (workers started with 'dask worker ADDRESS --nthreads 1' from the "
                              "project's folder and environment; no shared file system needed)")


def cluster_option_problem(options):
    """Why --workers/--scheduler cannot work in this Python (None when they can, or are not asked for):
    Blender's own Python may lack dask. Checked with the options, before any work is done."""
    chosen = "--workers" if options.workers else "--scheduler" if options.scheduler else None
    missing = [name for name in ("dask", "distributed") if importlib.util.find_spec(name) is None]
    if chosen is None or not missing:
        return None
    return (f"{chosen} needs the dask and distributed packages, which this Python ({sys.executable}) lacks "
            f"({' and '.join(missing)}): install them (pip install dask distributed) or leave {chosen} out")


def code_version():
    """A hash of the add-on's Python files: workers from another checkout would compute other lights."""
    digest = hashlib.sha256()
    for parent, folders, names in os.walk(ADDON_FOLDER):
        folders[:] = sorted(name for name in folders if name not in ("__pycache__", "wheels"))
        for name in sorted(names):
            if name.endswith(".py"):
                path = os.path.join(parent, name)
                digest.update(os.path.relpath(path, ADDON_FOLDER).replace(os.sep, "/").encode() + b"\0")
                with open(path, "rb") as stream:
                    digest.update(stream.read() + b"\0")
    return digest.hexdigest()[:16]


@contextlib.contextmanager
def connected(workers=None, scheduler=None):
    """A Dask client: of a new local cluster of ``workers`` worker processes, one task at a time each,
    or of the running scheduler at ``scheduler`` (with at least one worker). ClusterError otherwise."""
    import dask
    import distributed

    logging.getLogger("distributed").setLevel(logging.ERROR)  # a refused connection is our one line, not a log
    with contextlib.ExitStack() as stack:
        stack.enter_context(dask.config.set({"distributed.admin.large-graph-warning-threshold": "16GB"}))
        if scheduler:
            try:
                check_address(scheduler)  # a Client refused for its address would wait 60 s for its loop on exit
                client = stack.enter_context(distributed.Client(scheduler, set_as_default=False))
            except Exception as error:  # OSError when unreachable, ValueError or TypeError for a bad address
                raise ClusterError(f"cannot reach the Dask scheduler at {scheduler} ({error}); start it with "
                                   "'dask scheduler' or check --scheduler") from None
            try:
                client.wait_for_workers(1, timeout=WORKER_WAIT_SECONDS)
            except (TimeoutError, distributed.TimeoutError):
                raise ClusterError(f"the Dask scheduler at {scheduler} has had no worker for "
                                   f"{WORKER_WAIT_SECONDS} s; start some with 'dask worker {scheduler} "
                                   "--nthreads 1' from the project's environment") from None
        else:
            cluster = stack.enter_context(distributed.LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                silence_logs=logging.ERROR))
            client = stack.enter_context(distributed.Client(cluster, set_as_default=False))
            client.wait_for_workers(workers)
        yield client


def check_address(address):
    """ValueError where ``address`` is not one Dask can connect to: an unknown scheme, or no host and port
    where its transport needs them (tcp://HOST:PORT). Other transports (inproc, ucx) have addresses of their own."""
    from distributed.comm import parse_address
    from distributed.comm.registry import get_backend

    scheme, location = parse_address(address)
    try:
        get_backend(scheme).get_address_host_port(location)
    except NotImplementedError:
        pass


def identities(client, identify):
    """``identify()`` run on every worker: {worker address: what it returned}. ClusterError when a worker
    cannot run it (no bpy or no add-on there: started from another folder or environment)."""
    try:
        return client.run(identify)
    except InputCacheError:
        raise  # the worker's own line, naming its host and folder
    except Exception as error:
        raise ClusterError(f"a worker cannot work for this run ({type(error).__name__}: {error}); start the workers "
                           "from the project's folder and environment (docs/comparisons.md, 'On a cluster')") from None


def require_one(found, name, what, client_value, fix):
    """Refuse (ClusterError) workers that disagree on their identity's ``name`` (``what`` in the message)
    or disagree with this client's own value; the agreed value otherwise. ``found``: {address: identity}."""
    values = {}
    for address, identity in sorted(found.items()):
        values.setdefault(identity[name], []).append(address)
    if len(values) > 1:
        shown = "; ".join(f"{value} on {', '.join(addresses)}" for value, addresses in sorted(values.items()))
        raise ClusterError(f"the workers run different {what} versions ({shown}); {fix}")
    (value,) = values
    if value != client_value:
        raise ClusterError(f"the workers run {what} {value} and this client {client_value}; {fix}")
    return value


def thread_shares(found):
    """{host: threads for each worker there}: its cores shared among the workers it runs."""
    workers, cores = {}, {}
    for identity in found.values():
        workers[identity["host"]] = workers.get(identity["host"], 0) + 1
        cores[identity["host"]] = identity["cores"]
    return {host: max(1, cores[host] // count) for host, count in workers.items()}


def worker_basics():
    """What every worker tells about itself: its host, the cores it may use, and its code version;
    InputCacheError when it cannot keep input files, so that the run stops before any work is given."""
    try:
        cores = len(os.sched_getaffinity(0))  # as taskset or a batch system left them
    except AttributeError:  # Windows, macOS
        cores = os.cpu_count() or 1
    input_cache()
    return {"host": socket.gethostname(), "cores": cores, "code": code_version()}


def _held(data):
    return data


class Inputs:
    """Input files for the cluster's tasks, each read once by the client and held by the scheduler as the
    result of a task of its own: a task that needs it gets the bytes from a worker that has them (once per
    worker), and when every worker that had them dies, the scheduler makes them again. A file is let go
    when the last task that needs it is done."""

    def __init__(self, client):
        self.client = client
        self.held = {}  # path: [future, sha256, users]

    def use(self, path):
        """(file name, sha256 of the bytes read, future of them) for one more task that reads ``path``."""
        if path not in self.held:
            with open(path, "rb") as stream:
                data = stream.read()
            digest = hashlib.sha256(data).hexdigest()
            key = f"input-{os.path.basename(path)}-{digest[:12]}-{secrets.token_hex(4)}"
            future = self.client.submit(_held, data, key=key, pure=False)
            self.held[path] = [future, digest, 0]
        held = self.held[path]
        held[2] += 1
        return os.path.basename(path), held[1], held[0]

    def done(self, path):
        held = self.held[path]
        held[2] -= 1
        if held[2] == 0:
            del self.held[path]


def local_copy(name, sha256, data):
    """A file with ``data`` on this worker's host, named ``name``, in this user's input cache (found again
    by its content hash, so written once per host), so that programs that read files by path can read it.
    A copy found there is hashed the first time this process uses it, and written again from ``data``,
    with a warning, when it is not that file; InputCacheError when the cache cannot be used."""
    path = os.path.join(_private_folder(os.path.join(input_cache(), sha256)), name)
    try:
        found = os.lstat(path)
    except FileNotFoundError:
        found = _write_copy(path, sha256, data)
    else:
        if _verified.get(path) == _identity(found):
            return path
        problem = _copy_problem(path, found, sha256)
        if problem:
            log.warning("%s on %s was not the input file of its hash (%s); written again from the bytes the "
                        "cluster sent", path, socket.gethostname(), problem)
            found = _write_copy(path, sha256, data)
    _verified[path] = _identity(found)
    return path


def input_cache():
    """This user's input cache folder on this host, made where missing: ``$XDG_CACHE_HOME/median-cut-lights/
    inputs``, else ``~/.cache/median-cut-lights/inputs``, else (a user without a home folder, as a service
    account may be) ``<temporary folder>/median-cut-lights-<uid>/inputs``. The cache home or temporary
    folder is taken as the user set it up (a link to a scratch disk is followed); the folders below it must
    be this user's own, not symbolic links, and closed to others (InputCacheError otherwise; a mode of ours
    that lets others in is narrowed to 0700 with a warning). In a shared temporary folder that is enough:
    its sticky bit lets no one else rename or remove our folder."""
    home = os.environ.get("XDG_CACHE_HOME", "")
    if not os.path.isabs(home):  # unset, or relative: ignored, as the XDG specification asks
        user_home = os.path.expanduser("~")
        home = os.path.join(user_home, ".cache") if os.path.isabs(user_home) and os.path.isdir(user_home) else ""
    base, first = (home, CACHE_NAME) if home else (tempfile.gettempdir(), f"{CACHE_NAME}-{os.getuid()}")
    try:
        os.makedirs(base, 0o700, exist_ok=True)
    except OSError as error:
        raise _refused(base, f"cannot be made ({error.strerror or error})", SET_CACHE_HOME,
                       what="the input cache's home") from None
    base = os.path.realpath(base)
    mode = os.stat(base).st_mode
    if OWNERS_AND_MODES and mode & stat.S_IWOTH and not mode & stat.S_ISVTX:
        raise _refused(base, "may be written by anyone, who could replace the cache in it", SET_CACHE_HOME,
                       what="the input cache's home")
    return _private_folder(os.path.join(_private_folder(os.path.join(base, first)), "inputs"))


def _private_folder(path):
    """``path``, a folder made where missing, checked to be this user's only (as ``input_cache`` says)."""
    try:
        os.mkdir(path, 0o700)
    except FileExistsError:
        pass
    except OSError as error:
        raise _refused(path, f"cannot be made ({error.strerror or error})", SET_CACHE_HOME) from None
    found = os.lstat(path)
    if stat.S_ISLNK(found.st_mode):
        raise _refused(path, "is a symbolic link")
    if not stat.S_ISDIR(found.st_mode):
        raise _refused(path, "is not a folder")
    if OWNERS_AND_MODES:
        if found.st_uid != os.getuid():
            raise _refused(path, f"belongs to another user (uid {found.st_uid}, this worker runs as {os.getuid()})")
        if stat.S_IMODE(found.st_mode) & 0o077:
            os.chmod(path, 0o700)
            log.warning("the input cache folder %s on %s was open to other users (%s); made private (0700)", path,
                        socket.gethostname(), stat.filemode(found.st_mode))
    return path


def _refused(folder, why, remedy=f"remove it or {SET_CACHE_HOME}", what="the input cache folder"):
    """The one line a worker shows for a folder of its input cache that it may not use."""
    return InputCacheError(f"{what} {folder} on {socket.gethostname()} {why}; {remedy}")


def _identity(found):
    """What changes when a file at a path is replaced or written to."""
    return found.st_dev, found.st_ino, found.st_size, found.st_mtime_ns


def _copy_problem(path, found, sha256):
    """Why the file at ``path`` (``found``: its os.lstat) is not a copy to trust as the file of ``sha256``;
    None when it is. Another user's file, or one with other names, could be changed after it was hashed."""
    if not stat.S_ISREG(found.st_mode):
        return "not a regular file"
    if OWNERS_AND_MODES and found.st_uid != os.getuid():
        return f"owned by uid {found.st_uid}"
    if found.st_nlink != 1:
        return f"{found.st_nlink} hard links to it"
    if file_sha256(path) != sha256:
        return "other contents"
    return None


def _write_copy(path, sha256, data):
    """Write ``data`` to ``path`` through a new private file in its folder renamed over whatever is there;
    the new file's os.fstat. Two processes filling the cache at once both leave a whole copy, and a planted
    link or FIFO is replaced, not written through. (write_bytes_atomically would write through them, and
    give the new file a replaced file's owner: right for a user's output file, wrong here.)"""
    if hashlib.sha256(data).hexdigest() != sha256:
        raise OSError(f"the bytes of {os.path.basename(path)} arrived damaged")
    try:
        handle, temporary = tempfile.mkstemp(prefix=".tmp-", dir=os.path.dirname(path))
        try:
            with os.fdopen(handle, "wb") as stream:
                stream.write(data)
                stream.flush()
                written = os.fstat(stream.fileno())
            os.replace(temporary, path)
        except BaseException:
            os.unlink(temporary)
            raise
    except OSError as error:
        raise InputCacheError(f"cannot write {path} on {socket.gethostname()} ({error.strerror or error})") from None
    return written


def run_tasks(client, jobs, submit, finished):
    """Submit ``submit(job)`` for each job, a few per worker ahead of the results, and call
    ``finished(job, future)`` as each task ends, in the order they end. ``submit`` returns None for a
    job that needs no task (one it has finished itself: an input it could not read)."""
    import distributed

    pending = list(jobs)
    pending.reverse()
    running = distributed.as_completed(loop=client.loop)
    jobs_of = {}

    def top_up():
        ahead = TASKS_PER_WORKER * max(1, len(client.scheduler_info()["workers"]))
        while pending and running.count() < ahead:
            job = pending.pop()
            future = submit(job)
            if future is None:
                continue
            jobs_of[future.key] = job
            running.add(future)

    top_up()
    for future in running:
        finished(jobs_of.pop(future.key), future)
        future.release()
        top_up()
