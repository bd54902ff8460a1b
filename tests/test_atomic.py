import errno
import os
import subprocess
import sys
import textwrap

import pytest

from learner.io.atomic import atomic_write


def leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_writes_text_as_utf8_and_bytes_as_is(tmp_path):
    atomic_write(tmp_path / "a.txt", "héllo\n")
    assert (tmp_path / "a.txt").read_bytes() == "héllo\n".encode()
    atomic_write(tmp_path / "b.bin", b"\x00\xff")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\xff"
    assert leftovers(tmp_path) == []


def test_creates_missing_parent_folders(tmp_path):
    target = tmp_path / "x" / "y" / "z.json"
    atomic_write(str(target), "{}")
    assert target.read_text() == "{}"


def test_replaces_an_existing_file(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old content that is longer")
    atomic_write(target, "new")
    assert target.read_text() == "new"
    assert leftovers(tmp_path) == []


def test_new_file_gets_umask_permissions(tmp_path):
    atomic_write(tmp_path / "p.txt", "x")
    reference = tmp_path / "ref.txt"
    reference.write_text("x")
    assert (tmp_path / "p.txt").stat().st_mode == reference.stat().st_mode


def test_wrong_data_type_leaves_old_file(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old")
    with pytest.raises(TypeError, match="bytes or str, got int"):
        atomic_write(target, 42)  # type: ignore[arg-type]
    assert target.read_text() == "old"
    assert leftovers(tmp_path) == []


def test_unencodable_text_leaves_old_file(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old")
    with pytest.raises(UnicodeEncodeError):
        atomic_write(target, "bad \udcff surrogate")
    assert target.read_text() == "old"
    assert leftovers(tmp_path) == []


def test_failure_mid_write_leaves_old_file_intact(tmp_path):
    # A child process limits the size of any file it writes to 4 KiB (Python ignores
    # SIGXFSZ, so the write fails with EFBIG after 4 KiB have reached the temporary file).
    target = tmp_path / "tube.json"
    target.write_bytes(b"old tube")
    child = textwrap.dedent(
        f"""
        import resource, sys
        from learner.io.atomic import atomic_write
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
        try:
            atomic_write({str(target)!r}, b"n" * 1_000_000)
        except OSError as exc:
            print("failed", exc.errno)
            sys.exit(0)
        print("wrote")
        """
    )
    proc = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["failed", str(errno.EFBIG)]
    assert target.read_bytes() == b"old tube"
    assert leftovers(tmp_path) == []
    assert os.listdir(tmp_path) == ["tube.json"]
