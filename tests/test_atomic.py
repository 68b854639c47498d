"""Every file kfdqn writes goes through kfdqn.atomic: a failed write leaves the old file
exactly as it was and no temporary file behind; permissions are kept."""

from __future__ import annotations

import os
import stat

import pytest

from kfdqn.atomic import atomic_open, atomic_write_json, atomic_write_text


def test_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path):
    target = tmp_path / "rules.kfr"
    target.write_text("original\n")
    with pytest.raises(RuntimeError), atomic_open(target) as handle:
        handle.write(b"half of the new")
        raise RuntimeError("crash mid-write")
    assert target.read_text() == "original\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rules.kfr"]


def test_existing_file_keeps_its_permissions(tmp_path):
    target = tmp_path / "rules.kfr"
    target.write_text("a\n")
    os.chmod(target, 0o640)
    atomic_write_text(target, "b\r\n")
    assert stat.S_IMODE(target.stat().st_mode) == 0o640
    assert target.read_bytes() == b"b\r\n"  # line ends exactly as given


def test_new_file_gets_umask_permissions_not_owner_only(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_json(tmp_path / "results.json", {"b": 1, "a": 2})
    finally:
        os.umask(old)
    path = tmp_path / "results.json"
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert path.read_text() == '{\n  "a": 2,\n  "b": 1\n}\n'
