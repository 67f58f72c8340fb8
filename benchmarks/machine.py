"""What the benchmarks write beside their figures about the machine that gave them: its CPU, its
cores and its load average, and whether it was idle enough for the figures to be compared with
others (a loaded machine slows single- and multi-threaded programs differently)."""

import os

IDLE_LOAD = 1.0  # the highest 1-minute load average at which figures are comparable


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


def machine_report(loads):
    """One paragraph for a benchmark's output: the CPU, its cores, the 1-minute load averages
    ``loads`` taken during the run, and whether the figures may be compared."""
    measured = ", ".join(f"{load:.2f}" for load in loads)
    text = f"Machine: {cpu_model()}, {os.cpu_count()} cores; 1-minute load average {measured}."
    if not is_idle(loads):
        text += (f"\nNOT COMPARABLE: the load was above {IDLE_LOAD:g}, so other programs shared the cores; "
                 "compare these figures only with each other (the ratios of alternated runs), never with "
                 "figures taken on an idle machine.")
    return text


def is_idle(loads):
    return max(loads) <= IDLE_LOAD


def record(path, report, loads, force=False):
    """Write ``report`` to ``path`` (--record), all or nothing; refused, exiting with the reason, where the
    load rose above IDLE_LOAD during the runs, unless ``force``."""
    if not force and not is_idle(loads):
        raise SystemExit(f"not writing {path}: the load rose above {IDLE_LOAD:g} during the runs, so the figures "
                         "are not comparable (--force records them anyway)")
    from addon.core.output_file import write_bytes_atomically

    write_bytes_atomically(path, (report + "\n").encode())
