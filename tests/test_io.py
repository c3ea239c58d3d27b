import pytest

from topomap.errors import OutputError
from topomap.io import atomic_write


def test_atomic_write_refuses_existing_file(tmp_path):
    p = tmp_path / "out.bin"
    p.write_bytes(b"old")
    with pytest.raises(OutputError, match=r"exists; pass --overwrite"):
        atomic_write(p, b"new")
    assert p.read_bytes() == b"old"
    atomic_write(p, b"new", overwrite=True)
    assert p.read_bytes() == b"new"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.bin"]  # no temp file left


def test_atomic_write_missing_folder_and_folder_target(tmp_path):
    with pytest.raises(OutputError, match=r"does not exist"):
        atomic_write(tmp_path / "nope" / "x.bin", b"1")
    with pytest.raises(OutputError, match=r"is a folder"):
        atomic_write(tmp_path, b"1")
