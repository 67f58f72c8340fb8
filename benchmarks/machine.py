"""What the benchmarks write beside their figures about the machine that gave them: its CPU, its
cores and its load average, and whether it was idle enough for the figures to be compared with
others (a loaded machine slows single- and multi-threaded programs differently).

The load average after a round of runs counts the benchmark's own threads too, so on an idle
machine it rises above 1 by itself. What tells whether other programs shared the cores is the
load before the runs and, during them, the CPU time the whole machine spent (/proc/stat) less what
the benchmark and the processes it waited for spent (getrusage): the other programs' cores.
"""

import os
import time

try:
    import resource
except ImportError:  # Windows: the other programs' cores cannot be told, and the loads decide
    resource = None

IDLE_LOAD = 1.0  # the highest 1-minute load average before the runs at which figures are comparable
IDLE_OTHER_CORES = 0.25  # the most cores other programs may have used on average during the runs
MEASURED_SECONDS = 5.0  # the other programs' cores are told only over at least this long


def load_average():
    """The 1-minute load average."""
    return os.getloadavg()[0]


def cpu_model():
    """The CPU's model name (/proc/cpuinfo), or the platform's description elsewhere."""
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()


def _machine_busy_seconds():
    """CPU seconds the whole machine has spent busy since boot (/proc/stat), or None where it cannot be read."""
    try:
        with open("/proc/stat") as handle:
            fields = handle.readline().split()
    except OSError:
        return None
    if not fields or fields[0] != "cpu":
        return None
    user, nice, system, _idle, _iowait, irq, softirq, steal = (int(value) for value in fields[1:9])
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def _own_seconds():
    """CPU seconds of this process and of every child it has waited for, or None without getrusage."""
    if resource is None:
        return None
    return sum(usage.ru_utime + usage.ru_stime for usage in (resource.getrusage(resource.RUSAGE_SELF),
                                                            resource.getrusage(resource.RUSAGE_CHILDREN)))


_START = (time.monotonic(), _machine_busy_seconds(), _own_seconds())  # the benchmark starts with this module


def other_cores():
    """The cores other programs used on average since the benchmark started, or None where that cannot
    be told (no /proc/stat, or less than MEASURED_SECONDS since)."""
    started, busy, own = _START
    elapsed, busy_now = time.monotonic() - started, _machine_busy_seconds()
    if busy is None or busy_now is None or own is None or elapsed < MEASURED_SECONDS:
        return None
    return max(0.0, (busy_now - busy) - (_own_seconds() - own)) / elapsed


def machine_report(loads):
    """One paragraph for a benchmark's output: the CPU, its cores, the 1-minute load averages
    ``loads`` (the first before the runs), the other programs' cores, and whether the figures may be compared."""
    measured = ", ".join(f"{load:.2f}" for load in loads)
    text = f"Machine: {cpu_model()}, {os.cpu_count()} cores; 1-minute load average {measured}"
    others = other_cores()
    text += "." if others is None else f"; other programs used {others:.2f} cores on average during the runs."
    if not is_idle(loads):
        text += (f"\nNOT COMPARABLE: the load before the runs was above {IDLE_LOAD:g}, or other programs used "
                 f"more than {IDLE_OTHER_CORES:g} cores during them, so they shared the cores; compare these "
                 "figures only with each other (the ratios of alternated runs), never with figures taken on an "
                 "idle machine.")
    return text


def is_idle(loads):
    """Whether the machine was idle: the load before the runs (``loads[0]``) at most IDLE_LOAD, and the other
    programs' cores since at most IDLE_OTHER_CORES (where they cannot be told, every load in ``loads``)."""
    others = other_cores()
    if others is None:
        return max(loads) <= IDLE_LOAD
    return loads[0] <= IDLE_LOAD and others <= IDLE_OTHER_CORES


def add_record_options(parser):
    """--record FILE and --force, as every benchmark that records its report has them."""
    parser.add_argument("--record", metavar="FILE", help="also write the report to FILE, only if the machine was idle "
                                                         "(1-minute load average at most 1 before the runs, other "
                                                         "programs at most 0.25 cores during them)")
    parser.add_argument("--force", action="store_true", help="with --record: write it even under load")


def load_before_runs(arguments):
    """[the 1-minute load average now], the first of a run's loads; exits with the reason where --record
    (without --force) is asked on a machine that is not idle."""
    loads = [load_average()]
    if arguments.record and not arguments.force and not is_idle(loads):
        raise SystemExit(f"not measuring for --record {arguments.record}: the 1-minute load average is "
                         f"{loads[0]:.2f}, above 1, so the figures would not be comparable (--force records them "
                         "anyway)")
    return loads


def record(path, report, loads, force=False):
    """Write ``report`` to ``path`` (--record), all or nothing; refused, exiting with the reason, where the
    machine was not idle (is_idle), unless ``force``."""
    if not force and not is_idle(loads):
        raise SystemExit(f"not writing {path}: other programs shared the cores during the runs, so the figures "
                         "are not comparable (--force records them anyway)")
    from addon.core.output_file import write_bytes_atomically

    write_bytes_atomically(path, (report + "\n").encode())
