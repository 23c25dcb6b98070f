"""Files that a parameter or a command line names are read with a size limit; no rclpy here.

A node reads the files its parameters name (``parameter_set``, a parameter
YAML from ``calibrate``; imu_node's ``emulator_scenario``), and rcl reads every
``--params-file``. Such a name is typed by hand, so it can be wrong in ways
that used to hang or crash the node instead of stopping it with one line:

- ``parameter_set: /dev/zero`` never ends: ``read()`` filled memory until a
  MemoryError (issue 30). A FIFO blocks ``open()`` until a writer comes.
- A large file is parsed for minutes: rcl's YAML parser took 11.6 min of
  full CPU on a 50 MB ``--params-file``, ignoring SIGINT meanwhile (its time
  grows with the square of the number of parameters: 26 s for 2 MB, about
  7 s for 1 MiB, 0.3 s for 200 kB, on this project's 2-core machine).

So :func:`check_file` refuses anything but a regular file of at most
:data:`FILE_SIZE_LIMIT` bytes (1 MiB; the robot file is a few kB, a parameter
set about 3 kB) before anything opens it, and :func:`read_bytes` also stops
reading at the limit, for a file that grew after the check or that reports no
size (``/proc``). Both raise :class:`FileRefusedError`, a ValueError whose
message names the path and the limit: a node's start turns a ValueError into
one line, ``<node>: bad parameter: ...``, and exit status 1
(:mod:`balbot_node.runtime`).
"""

import os
import stat

__all__ = ['FILE_SIZE_LIMIT', 'FileRefusedError', 'check_file', 'describe_size', 'read_bytes']

#: Largest file [bytes] that a parameter or ``--params-file`` may name: 1 MiB.
FILE_SIZE_LIMIT = 1 << 20

# What stat's file type is, for the message about a file that is not a regular one.
_KINDS = (
    (stat.S_ISDIR, 'a directory'),
    (stat.S_ISCHR, 'a character device'),
    (stat.S_ISBLK, 'a block device'),
    (stat.S_ISFIFO, 'a FIFO'),
    (stat.S_ISSOCK, 'a socket'),
)


class FileRefusedError(ValueError):
    """A named file is not a regular file or is over the size limit; the message names both."""


def describe_size(limit):
    """A byte count as the messages give it: ``'1 MiB'``, ``'64 KiB'``, else ``'1000 bytes'``.

    Parameters
    ----------
    limit : int
        Bytes.

    Returns
    -------
    str
    """
    for unit, size in (('MiB', 1 << 20), ('KiB', 1 << 10)):
        if limit >= size and limit % size == 0:
            return f'{limit // size} {unit}'
    return f'{limit} bytes'


def check_file(path, limit=FILE_SIZE_LIMIT, what='file'):
    """Refuse ``path`` before anything opens it: not a regular file, or over ``limit`` bytes.

    Parameters
    ----------
    path : str or path-like
        The file; a symbolic link is followed, as ``open()`` would.
    limit : int, optional
        Largest size accepted [bytes].
    what : str, optional
        What the file is, for the message (``'parameter set'``, ``'params file'``).

    Returns
    -------
    int
        The file's size [bytes].

    Raises
    ------
    FileRefusedError
        Not a regular file, or larger than ``limit``.
    OSError
        ``stat`` failed (missing, no permission): left to the caller, which already reports those.
    """
    status = os.stat(path)
    if not stat.S_ISREG(status.st_mode):
        kind = next((name for test, name in _KINDS if test(status.st_mode)), 'not a regular file')
        raise FileRefusedError(f'{what} {path} is {kind}, not a regular file of at most {describe_size(limit)}')
    if status.st_size > limit:
        raise FileRefusedError(f'{what} {path} is {status.st_size} bytes, over the {describe_size(limit)} limit')
    return status.st_size


def read_bytes(path, limit=FILE_SIZE_LIMIT, what='file'):
    """The content of ``path``, refused as :func:`check_file` refuses it and never more than ``limit`` bytes read.

    Bytes, not text: ``yaml.safe_load`` takes them and finds the encoding (UTF-8, or UTF-16 with a byte order
    mark) as YAML specifies.

    Parameters
    ----------
    path : str or path-like
    limit : int, optional
        Largest size accepted [bytes].
    what : str, optional
        What the file is, for the message.

    Returns
    -------
    bytes

    Raises
    ------
    FileRefusedError
        Not a regular file, or more than ``limit`` bytes.
    OSError
        It cannot be read.
    """
    check_file(path, limit, what)  # first: open() itself blocks on a FIFO
    with open(path, 'rb') as stream:
        # One byte past the limit tells a file that grew since the stat (or a /proc file, which says 0) from one
        # that fits, without reading more than that.
        content = stream.read(limit + 1)
    if len(content) > limit:
        raise FileRefusedError(f'{what} {path} is over the {describe_size(limit)} limit')
    return content
