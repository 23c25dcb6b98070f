"""Files named by parameters: refused unread when not regular or over the limit (issue 30)."""

import os

import pytest

from balbot_model import params
from balbot_model.file_limits import FILE_SIZE_LIMIT, FileRefusedError, check_file, describe_size, read_bytes


def test_the_limit_is_one_mebibyte_and_says_so():
    assert FILE_SIZE_LIMIT == 1 << 20
    assert describe_size(FILE_SIZE_LIMIT) == '1 MiB'
    assert describe_size(64 << 10) == '64 KiB'
    assert describe_size(1000) == '1000 bytes'


def test_a_small_regular_file_is_read_whole(tmp_path):
    path = tmp_path / 'set.yaml'
    path.write_bytes(b'name: x\n')
    assert check_file(path) == 8
    assert read_bytes(path) == b'name: x\n'


def test_a_file_over_the_limit_is_refused_with_its_path_size_and_the_limit(tmp_path):
    path = tmp_path / 'big.yaml'
    path.write_bytes(b'#' * 101)
    with pytest.raises(FileRefusedError, match=rf'^set {path} is 101 bytes, over the 100 bytes limit$'):
        read_bytes(path, limit=100, what='set')
    assert read_bytes(path, limit=101) == b'#' * 101


@pytest.mark.parametrize(('path', 'kind'), [('/dev/zero', 'a character device'), ('/', 'a directory')])
def test_a_file_that_is_not_regular_is_refused_unread(path, kind):
    with pytest.raises(FileRefusedError, match=f'^file {path} is {kind}, not a regular file of at most 1 MiB$'):
        read_bytes(path)


def test_a_fifo_is_refused_without_blocking_in_open(tmp_path):
    fifo = tmp_path / 'pipe'
    os.mkfifo(fifo)
    with pytest.raises(FileRefusedError, match='a FIFO'):
        read_bytes(fifo)  # open() would wait for a writer for ever


def test_a_file_that_reports_no_size_is_still_read_only_up_to_the_limit():
    # /proc files say 0 bytes to stat: the read itself must stop at the limit.
    assert os.stat('/proc/self/environ').st_size == 0
    with pytest.raises(FileRefusedError, match='over the 1 bytes limit'):
        read_bytes('/proc/self/environ', limit=1)


def test_a_missing_file_is_an_os_error_as_before(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_bytes(tmp_path / 'absent.yaml')


def test_parameter_set_dev_zero_is_a_parameter_error_naming_path_and_limit():
    with pytest.raises(params.ParameterError, match=r'^parameter set /dev/zero is a character device, .*1 MiB$'):
        params.load('/dev/zero')


def test_a_parameter_set_over_the_limit_is_refused_unread(tmp_path):
    path = tmp_path / 'huge.yaml'
    with path.open('wb') as stream:
        stream.truncate(FILE_SIZE_LIMIT + 1)  # sparse: no megabyte written
    with pytest.raises(params.ParameterError, match=f'{FILE_SIZE_LIMIT + 1} bytes, over the 1 MiB limit'):
        params.load(path)


def test_a_set_given_by_path_still_loads(tmp_path):
    path = tmp_path / 'copy.yaml'
    path.write_bytes(params.set_path('paper_a1').read_bytes())
    assert params.load(path).body == params.load('paper_a1').body
