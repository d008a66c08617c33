"""Peak resident memory of the current process, for the benchmarks' fresh-interpreter points."""
import resource
import sys


def peak_rss_mb() -> float:
    """This process's peak resident memory [MB]: ``VmHWM`` of ``/proc/self/status``, the high
    -water mark of its own address space. ``getrusage``'s ``ru_maxrss`` is no measure in a
    child of pytest: Linux carries the maximum across ``fork`` and ``exec``, so a child
    reports the parent's peak whenever that is larger (every scaling point once read 1392 MB,
    pytest's). Where ``/proc`` is absent (not Linux), ``ru_maxrss``."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    scale = 1024.0 if sys.platform != "darwin" else 1024.0 ** 2  # kB on Linux, bytes on macOS
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / scale

