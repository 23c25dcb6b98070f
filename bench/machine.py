"""The machine a benchmark ran on, for its JSON and the README tables."""

import os
import platform
from pathlib import Path


def cpu_model():
    for line in Path('/proc/cpuinfo').read_text().splitlines():
        if line.startswith('model name'):
            return line.split(':', 1)[1].strip()
    return platform.processor() or 'unknown'


def machine_description():
    """CPU model, core count (``nproc``), Python version, platform, and the load when asked."""
    return {'cpu': cpu_model(), 'nproc': len(os.sched_getaffinity(0)), 'python': platform.python_version(),
            'platform': platform.platform(), 'load_average': [round(v, 2) for v in os.getloadavg()]}
