"""The mission store keeps exactly what was committed and refuses files it cannot trust."""

from __future__ import annotations

import hashlib
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from fsm.bricks import Brick, Status
from fsm.store import _SCHEMA_V1, SCHEMA_VERSION, MissionStore, StoreError, read_info

pytestmark = pytest.mark.timeout(30)


def _brick(i: int, status: str = Status.IN_PILE, **kw) -> Brick:
    return Brick(id=i, key=f"p{i}", type="R", status=status, pose=(i, 0.0, 0.1, 0.0), **kw)


def _fill(path: Path, n: int = 3) -> None:
    s = MissionStore.open(path, "ugv")
    s.commit(state="a", action="a", ctx={"n": 1}, bricks=[_brick(i) for i in range(n)],
             source="idle", event="start", t=1.0)  # fmt: skip
    s.commit(state="b", action="b", ctx={"n": 2}, bricks=[_brick(0, Status.HELD)],
             source="a", event="ok", t=2.0)  # fmt: skip
    s.close()


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_reopen_returns_the_last_committed_state_and_bricks(tmp_path: Path) -> None:
    db = tmp_path / "ugv.db"
    _fill(db)
    s = MissionStore.open(db, "ugv")
    rec = s.load()
    assert (rec.state, rec.action, rec.ctx, rec.seq) == ("b", "b", {"n": 2}, 2)
    assert [b.status for b in s.bricks()] == ["held", "in_pile", "in_pile"]
    assert [t.dest for t in s.transitions()] == ["a", "b"]
    assert s._db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert s._db.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL
    s.close()


def test_a_failing_brick_change_rolls_back_the_state_change_too(tmp_path: Path) -> None:
    db = tmp_path / "ugv.db"
    _fill(db)
    s = MissionStore.open(db, "ugv")
    dup = Brick(id=99, key="p1", type="R", status=Status.IN_PILE)  # same identity as brick 1
    with pytest.raises(StoreError, match="write failed"):
        s.commit(state="c", action="c", ctx={}, bricks=[_brick(2, Status.HELD), dup],
                 source="b", event="ok", t=3.0)  # fmt: skip
    assert s.load().state == "b"
    assert [b.status for b in s.bricks()] == ["held", "in_pile", "in_pile"]
    s.close()


def test_two_bricks_cannot_be_placed_in_one_slot(tmp_path: Path) -> None:
    db = tmp_path / "ugv.db"
    s = MissionStore.open(db, "ugv")
    a = _brick(1, Status.PLACED, slot="C:0:0")
    b = _brick(2, Status.PLACED, slot="C:0:0")
    with pytest.raises(StoreError):
        s.commit(state="x", action=None, ctx={}, bricks=[a, b], source="", event="", t=0)
    s.close()


def test_a_version_1_store_is_migrated_keeping_its_bricks(tmp_path: Path) -> None:
    db = tmp_path / "old.db"
    c = sqlite3.connect(db)
    c.executescript(_SCHEMA_V1)
    c.execute("INSERT INTO meta VALUES ('robot', 'ugv')")
    c.execute(
        "INSERT INTO bricks (id, key, type, status, pose_source) VALUES (1, 'p1', 'O', 'held', 'x')"
    )
    c.execute("INSERT INTO machine VALUES (1, 'manipulation_grip', 'grip', '{}', 7)")
    c.execute("PRAGMA user_version = 1")
    c.commit()
    c.close()
    s = MissionStore.open(db, "ugv")
    assert s.load().state == "manipulation_grip"
    assert s.bricks()[0].status == "held" and s.bricks()[0].confidence == 0.0
    assert s._db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    s.commit(state="y", action=None, ctx={}, bricks=[], source="x", event="e", t=0)
    assert s.transitions()[-1].seq == 8
    s.close()


def _assert_refused(db: Path, match: str) -> None:
    before = _sha(db)
    with pytest.raises(StoreError, match=match):
        MissionStore.open(db, "ugv")
    with pytest.raises(StoreError, match=match):
        read_info(db, "ugv")
    assert _sha(db) == before


def test_a_newer_schema_is_refused_and_left_untouched(tmp_path: Path) -> None:
    db = tmp_path / "ugv.db"
    _fill(db)
    c = sqlite3.connect(db)
    c.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    c.commit()
    c.close()
    _assert_refused(db, "newer than this brickwork")


def test_a_truncated_store_is_refused_and_left_untouched(tmp_path: Path) -> None:
    db = tmp_path / "ugv.db"
    _fill(db, n=300)
    data = db.read_bytes()
    db.write_bytes(data[: len(data) // 2])
    _assert_refused(db, "truncated")


def test_an_empty_file_is_not_taken_for_a_new_mission(tmp_path: Path) -> None:
    db = tmp_path / "ugv.db"
    db.write_bytes(b"")
    _assert_refused(db, "empty")


def test_a_corrupt_page_is_refused_and_left_untouched(tmp_path: Path) -> None:
    db = tmp_path / "ugv.db"
    _fill(db, n=300)
    data = bytearray(db.read_bytes())
    data[2 * 4096 : 3 * 4096] = b"\xa5" * 4096  # one whole b-tree page
    db.write_bytes(bytes(data))
    _assert_refused(db, "corrupt")


def test_a_foreign_file_is_refused(tmp_path: Path) -> None:
    db = tmp_path / "ugv.db"
    db.write_text("x" * 5000)
    _assert_refused(db, "not an SQLite database")


def test_a_store_of_the_other_robot_is_refused(tmp_path: Path) -> None:
    db = tmp_path / "ugv.db"
    _fill(db)
    with pytest.raises(StoreError, match="belongs to robot 'ugv'"):
        MissionStore.open(db, "uav")


def test_status_of_a_missing_store_does_not_create_one(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match="no such file"):
        read_info(tmp_path / "none.db", "ugv")
    assert not (tmp_path / "none.db").exists()


def test_a_full_database_keeps_the_last_committed_state(tmp_path: Path) -> None:
    db = tmp_path / "ugv.db"
    _fill(db)
    s = MissionStore.open(db, "ugv")
    pages = s._db.execute("PRAGMA page_count").fetchone()[0]
    s._db.execute(f"PRAGMA max_page_count = {pages}")
    big = [_brick(i, pose_source="x" * 3000) for i in range(10, 60)]
    with pytest.raises(StoreError, match="disk full"):
        s.commit(state="c", action=None, ctx={}, bricks=big, source="b", event="e", t=3)
    s.close()
    s = MissionStore.open(db, "ugv")
    assert s.load().state == "b" and len(s.bricks()) == 3
    s.close()


CHILD = textwrap.dedent(
    """
    import resource, signal, sys
    from fsm.bricks import Brick
    from fsm.store import MissionStore, StoreError
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # get EFBIG instead of being killed
    s = MissionStore.open(sys.argv[1], "ugv")
    resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[2]), int(sys.argv[2])))
    big = [Brick(id=i, key=f"q{i}", type="R", status="in_pile", pose_source="x" * 3000)
           for i in range(100, 400)]
    try:
        s.commit(state="c", action=None, ctx={}, bricks=big, source="b", event="e", t=3)
    except StoreError as e:
        print(e)
        sys.exit(3)
    """
)


def test_a_full_disk_gives_a_clear_error_and_keeps_the_file(tmp_path: Path) -> None:
    db = tmp_path / "ugv.db"
    _fill(db)
    c = sqlite3.connect(db)
    c.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    c.close()
    before = _sha(db)
    limit = db.stat().st_size + 8192  # the WAL may grow a little, the commit needs ~1 MB
    r = subprocess.run([sys.executable, "-c", CHILD, str(db), str(limit)], capture_output=True,
                       text=True, timeout=20)  # fmt: skip
    assert r.returncode == 3, r.stderr
    assert "disk full" in r.stdout and "last committed state is kept" in r.stdout
    assert _sha(db) == before
    s = MissionStore.open(db, "ugv")
    assert s.load().state == "b" and len(s.bricks()) == 3
    s.close()


def _killed_writer(db: Path, sql: str) -> None:
    """A writer that commits `sql` in WAL mode and dies before any checkpoint (os._exit)."""
    import subprocess
    import sys

    code = (
        "import os, sqlite3, sys\n"
        "c = sqlite3.connect(sys.argv[1], isolation_level=None)\n"
        "c.execute('PRAGMA journal_mode = WAL'); c.execute('PRAGMA wal_autocheckpoint = 0')\n"
        "c.executescript(sys.argv[2])\n"
        "os._exit(0)\n"
    )
    subprocess.run([sys.executable, "-c", code, str(db), sql], check=True, timeout=30)


@pytest.mark.parametrize("keep_shm", [True, False])
@pytest.mark.parametrize(
    ("sql", "match"),
    [
        (f"PRAGMA user_version = {SCHEMA_VERSION + 1};", "newer than this brickwork"),
        ("UPDATE meta SET value = 'uav' WHERE key = 'robot';", "belongs to robot 'uav'"),
    ],
)
def test_a_bad_store_with_a_wal_from_a_killed_writer_is_left_byte_for_byte(
    tmp_path: Path, sql: str, match: str, keep_shm: bool
) -> None:
    db = tmp_path / "ugv.db"
    _fill(db)
    _killed_writer(db, sql)
    wal, shm = db.with_name(db.name + "-wal"), db.with_name(db.name + "-shm")
    assert wal.stat().st_size > 0  # the commit is only in the WAL
    if not keep_shm:
        shm.unlink()  # without it a read-only connection cannot read the WAL: the replay path
    files = [p for p in (db, wal, shm) if p.exists()]
    before = {p: _sha(p) for p in files}
    with pytest.raises(StoreError, match=match):
        MissionStore.open(db, "ugv")
    with pytest.raises(StoreError, match=match):
        read_info(db, "ugv")
    assert sorted(p for p in (db, wal, shm) if p.exists()) == sorted(files)
    assert {p: _sha(p) for p in files} == before


def test_a_good_store_with_a_wal_from_a_killed_writer_opens_with_its_last_commit(
    tmp_path: Path,
) -> None:
    db = tmp_path / "ugv.db"
    _fill(db)
    _killed_writer(db, "INSERT INTO meta VALUES ('note', 'committed before the kill');")
    db.with_name(db.name + "-shm").unlink()
    s = MissionStore.open(db, "ugv")
    try:
        assert s._db.execute("SELECT value FROM meta WHERE key = 'note'").fetchone() == (
            "committed before the kill",
        )
    finally:
        s.close()
