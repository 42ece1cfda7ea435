"""The one guarded reader of input files: regular files only, checked on the descriptor, never more
than the cap (by size, and while reading for files that grow)."""

from __future__ import annotations

import io
import os
import signal
import socket
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from swarmchoreo.core import inputs
from swarmchoreo.core.inputs import InputFile, describe_size, file_kind, open_input, read_input


class Refused(ValueError):
    """The caller's typed error in these tests."""


def refuse(message: str) -> Refused:
    return Refused(message)


@pytest.fixture(autouse=True)
def no_hang() -> Iterator[None]:
    """A read that blocks (a FIFO without a writer) fails the test after 5 s instead of hanging it."""
    if not hasattr(signal, "SIGALRM"):
        yield
        return

    def timeout(signum: int, frame: object) -> None:
        raise TimeoutError("the read blocked")

    previous = signal.signal(signal.SIGALRM, timeout)
    signal.alarm(5)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def test_a_regular_file_is_read_whole(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    path.write_bytes(b"t,x\n0,1\n")
    assert read_input(path, what="flight log", max_bytes=8, error=refuse) == b"t,x\n0,1\n"  # exactly the cap
    with open_input(path, what="flight log", max_bytes=100, error=refuse) as fh:
        assert isinstance(fh, InputFile) and isinstance(fh, io.BufferedReader)
        assert fh.path == str(path) and fh.size == 8 and fh.max_bytes == 100 and fh.what == "flight log"
        assert list(fh) == [b"t,x\n", b"0,1\n"]
        fh.seek(2)
        assert fh.read(2) == b"x\n"
    assert fh.closed


def test_a_symbolic_link_to_a_regular_file_is_followed(tmp_path: Path) -> None:
    (tmp_path / "real.csv").write_bytes(b"data")
    (tmp_path / "link.csv").symlink_to(tmp_path / "real.csv")
    assert read_input(tmp_path / "link.csv", what="flight log", max_bytes=10, error=refuse) == b"data"


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
def test_a_fifo_without_a_writer_is_refused_at_once(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    os.mkfifo(path)
    with pytest.raises(Refused) as info:
        open_input(path, what="flight log", max_bytes=10, error=refuse)
    assert str(info.value) == f"{path}: a FIFO (named pipe), not a flight log: only regular files are read"


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero")
def test_a_device_is_refused(tmp_path: Path) -> None:
    with pytest.raises(Refused, match=r"^/dev/zero: a device, not a song: only regular files are read$"):
        read_input("/dev/zero", what="song", max_bytes=10, error=refuse)


def test_a_directory_is_refused(tmp_path: Path) -> None:
    with pytest.raises(Refused) as info:
        read_input(tmp_path, what="show file", max_bytes=10, error=refuse)
    assert str(info.value) == f"{tmp_path}: a directory, not a show file: only regular files are read"


@pytest.mark.skipif(not hasattr(socket, "AF_UNIX"), reason="no Unix sockets")
def test_a_socket_is_refused() -> None:
    with tempfile.TemporaryDirectory(dir="/tmp") as folder:  # socket paths must stay short
        path = Path(folder) / "s.csv"
        server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            server.bind(str(path))
            with pytest.raises(Refused, match=r": a socket, not an input file: only regular files are read$"):
                read_input(path, what="input file", max_bytes=10, error=refuse)
        finally:
            server.close()


def test_a_missing_file_is_the_os_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        open_input(tmp_path / "nope.csv", what="flight log", max_bytes=10, error=refuse)


def test_a_file_larger_than_the_cap_is_refused_by_its_size_before_reading(tmp_path: Path) -> None:
    path = tmp_path / "big.csv"
    with path.open("wb") as fh:
        fh.truncate(9 * 1024 * 1024 + 5)  # sparse: nothing is written, nothing need be read
    with pytest.raises(Refused) as info:
        open_input(path, what="response file", max_bytes=8 * 1024 * 1024, error=refuse)
    assert str(info.value) == (f"{path}: the response file is 9.0 MiB (9437189 bytes), larger than the cap on a "
                               "response file: 8 MiB (8388608 bytes)")


def test_a_file_that_grows_past_the_cap_while_read_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "grows.csv"
    path.write_bytes(b"x" * 100)
    with open_input(path, what="flight log", max_bytes=1000, error=refuse) as fh:
        with path.open("ab") as writer:
            writer.write(b"y" * 5000)
        with pytest.raises(Refused, match="grew past the cap on a flight log \\(1000 bytes\\) while it was read"):
            fh.read()
    path.write_bytes(b"z\n" * 10)
    with open_input(path, what="flight log", max_bytes=100, error=refuse) as fh:
        with path.open("ab") as writer:
            writer.write(b"w\n" * 1000)
        with pytest.raises(Refused, match="grew past"):
            for _ in fh:  # line by line, through the buffer
                pass


def test_npz_archives_are_read_through_the_guarded_file(tmp_path: Path) -> None:
    """plan.npz: numpy reads the seekable guarded file, no second copy of the bytes."""
    path = tmp_path / "plan.npz"
    np.savez(path, a=np.arange(1000.0), b=np.eye(3))
    with open_input(path, what="plan file", max_bytes=inputs.MAX_PLAN_ARRAYS_BYTES, error=refuse) as fh:
        with np.load(fh) as data:
            assert np.array_equal(data["a"], np.arange(1000.0)) and np.array_equal(data["b"], np.eye(3))


def test_caps_and_names() -> None:
    assert inputs.MAX_SHOW_BYTES == 8 * 1024 * 1024
    assert inputs.MAX_RESPONSE_BYTES < inputs.MAX_SONG_BYTES < inputs.MAX_FLIGHT_LOG_BYTES
    assert inputs.FLIGHT_LOG_MEMORY_BUDGET >= inputs.MAX_FLIGHT_LOG_BYTES
    for name in ("MAX_SHOW_BYTES", "MAX_RESPONSE_BYTES", "MAX_FLIGHT_LOG_BYTES", "FLIGHT_LOG_MEMORY_BUDGET",
                 "MAX_SONG_BYTES", "MAX_PLAN_ARRAYS_BYTES", "MAX_PLAN_TEXT_BYTES"):
        assert name in inputs.__all__
    assert describe_size(812) == "812 bytes" and describe_size(512 * 1024 * 1024) == "512 MiB"
    assert describe_size(1536) == "1.5 KiB" and describe_size(3 * 1024**3) == "3 GiB"
    assert file_kind(0o100644) == "a regular file" and file_kind(0o010644) == "a FIFO (named pipe)"
    assert file_kind(0o020644) == "a device" and file_kind(0o040755) == "a directory"
    assert file_kind(0o140755) == "a socket"
