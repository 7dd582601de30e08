"""The device a benchmark runs on, its synchronisation and its peak memory (CPU: the process's
peak RSS; accelerators: ``max_memory_allocated``)."""

__all__ = ['default_device', '_accelerator', '_cpu_peak_start', '_cpu_peak_end',
           '_proc_status_mib']


def _proc_status_mib(key: str) -> float:
    """A memory field of /proc/self/status (``VmRSS``, ``VmHWM``) in MiB."""
    with open('/proc/self/status') as f:
        for line in f:
            if line.startswith(key + ':'):
                return float(line.split()[1]) / 1024.0  # kB
    raise KeyError(key)


def _cpu_peak_start():
    """Reset the peak RSS (Linux: ``5`` into /proc/self/clear_refs resets VmHWM) and return
    (baseline MiB, kind); falls back to ru_maxrss, which never resets (then only the first
    measurement of a process is meaningful)."""
    try:
        with open('/proc/self/clear_refs', 'w') as f:
            f.write('5')
        return _proc_status_mib('VmRSS'), 'VmHWM'
    except OSError:
        import resource
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 'ru_maxrss'


def _cpu_peak_end(kind: str) -> float:
    if kind == 'VmHWM':
        return _proc_status_mib('VmHWM')
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _accelerator(dev):
    """The torch device module of a non-CPU device (``torch.<type>``: synchronize / memory
    statistics), or None on CPU; written without naming a device type."""
    import torch
    return None if dev.type == 'cpu' else getattr(torch, dev.type)


def default_device():
    """The current accelerator if torch has one, else the CPU."""
    import torch
    acc = getattr(torch, 'accelerator', None)
    if acc is not None and acc.is_available():
        return acc.current_accelerator()
    return torch.device('cpu')
