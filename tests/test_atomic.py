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


def test_a_killed_writers_temporary_file_is_swept_on_the_next_write(tmp_path):
    # A child stopped by SIGKILL between creating its temporary file and the rename (it
    # blocks in fsync's place) leaves the file behind; the next write to the target sweeps it.
    target = tmp_path / "tube.json"
    target.write_bytes(b"old tube")
    child = textwrap.dedent(
        f"""
        import os, signal
        from learner.io import atomic
        def stop(fd):
            print("written", flush=True)
            os.kill(os.getpid(), signal.SIGKILL)
        atomic.os.fsync = stop
        atomic.atomic_write({str(target)!r}, b"new tube")
        """
    )
    proc = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True)
    assert proc.returncode == -9 and proc.stdout.split() == ["written"], proc
    stale = leftovers(tmp_path)
    assert len(stale) == 1 and stale[0].startswith(".tube.json.")
    assert target.read_bytes() == b"old tube"
    other = tmp_path / ".other.json.99999999-0123456789ab.tmp"  # another file's: left alone
    other.write_bytes(b"x")
    atomic_write(target, b"newer tube")
    assert target.read_bytes() == b"newer tube"
    assert leftovers(tmp_path) == [other.name]


def test_sweep_keeps_live_writers_and_young_files_of_unknown_writers(tmp_path):
    from learner.io.atomic import OLD_TMP_AGE, sweep_stale

    target = tmp_path / "t.csv"
    mine = tmp_path / f".t.csv.{os.getpid()}-aaaaaaaaaaaa.tmp"  # this process's: in flight
    old_style = tmp_path / ".t.csv.bbbbbbbbbbbb.tmp"  # no process id: swept when old
    dead = tmp_path / ".t.csv.4194303-cccccccccccc.tmp"  # above Linux's largest pid
    for f in (mine, old_style, dead):
        f.write_bytes(b"x")
    assert sweep_stale(target) == [dead]
    aged = os.stat(old_style).st_mtime - OLD_TMP_AGE - 1
    os.utime(old_style, (aged, aged))
    assert sweep_stale(target) == [old_style]
    assert leftovers(tmp_path) == [mine.name]
