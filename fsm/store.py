"""The mission store: one SQLite file per robot holding the brick table and the machine state.

What is on disk is always a state the mission really reached: the machine's new state, the
action now in flight, its context and every brick change go in ONE transaction
(WAL, synchronous=FULL). A file that is not a valid store of this robot is never replaced by
a silently new mission: opening it raises `StoreError` and leaves its bytes untouched.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sqlite3
import struct
import tempfile
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from fsm.bricks import Brick
from runtime.errors import BrickworkError

SCHEMA_VERSION = 2
_MAGIC = b"SQLite format 3\x00"

# Version 1 was the first field release: bricks and machine state, no transition log.
_SCHEMA_V1 = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE bricks (
    id INTEGER PRIMARY KEY,
    key TEXT NOT NULL UNIQUE,
    type TEXT NOT NULL,
    status TEXT NOT NULL,
    pose TEXT,
    pose_source TEXT NOT NULL,
    bin INTEGER,
    level INTEGER,
    slot TEXT,
    attempts INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE machine (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    state TEXT NOT NULL,
    action TEXT,
    ctx TEXT NOT NULL,
    seq INTEGER NOT NULL
);
"""


def _migrate_1_to_2(db: sqlite3.Connection) -> None:
    # v2 keeps every transition (for the timeline picture and the kill campaign's coverage)
    # and the detection confidence that orders pick retries.
    db.execute("ALTER TABLE bricks ADD COLUMN confidence REAL NOT NULL DEFAULT 0")
    db.execute("ALTER TABLE bricks ADD COLUMN colour TEXT NOT NULL DEFAULT ''")
    db.execute(
        "CREATE TABLE transitions (seq INTEGER PRIMARY KEY, t REAL NOT NULL, "
        "source TEXT NOT NULL, event TEXT NOT NULL, dest TEXT NOT NULL)"
    )
    db.execute("CREATE UNIQUE INDEX bricks_slot ON bricks(slot) WHERE status = 'placed'")


MIGRATIONS = {1: _migrate_1_to_2}  # from-version -> step to from-version + 1


class StoreError(BrickworkError):
    """The mission store cannot be used as it is; the message says what, where and how to fix."""

    exit_code = 3


@dataclass(frozen=True)
class MachineRecord:
    state: str
    action: str | None
    ctx: dict
    seq: int


@dataclass(frozen=True)
class Transition:
    seq: int
    t: float
    source: str
    event: str
    dest: str


@dataclass
class StoreInfo:
    path: str
    robot: str
    schema: int
    machine: MachineRecord | None
    bricks: list[Brick] = field(default_factory=list)


def _check_header(path: Path) -> None:
    """Catch what SQLite would open without complaint: empty and truncated files."""
    size = path.stat().st_size
    if size == 0:
        raise StoreError(
            f"mission store {path}: file is empty (truncated?); not starting a new mission over it"
        )
    with path.open("rb") as f:
        head = f.read(100)
    if len(head) < 100 or not head.startswith(_MAGIC):
        raise StoreError(f"mission store {path}: not an SQLite database (corrupt or foreign file)")
    (page_size,) = struct.unpack(">H", head[16:18])
    page_size = 65536 if page_size == 1 else page_size
    pages, counter, valid_for = (
        struct.unpack(">I", head[28:32])
        + struct.unpack(">I", head[24:28])
        + (struct.unpack(">I", head[92:96]))
    )
    if page_size < 512 or page_size & (page_size - 1):
        raise StoreError(f"mission store {path}: corrupt header (page size {page_size})")
    # A kill during a checkpoint can leave the header ahead of the file's end; the WAL still
    # holds those pages and SQLite finishes the checkpoint, so only judge the size without one.
    wal = path.with_name(path.name + "-wal")
    in_wal = wal.exists() and wal.stat().st_size > 0
    if not in_wal and ((counter == valid_for and size < pages * page_size) or size % page_size):
        raise StoreError(
            f"mission store {path}: truncated ({size} bytes, header says {pages} pages of {page_size})"
        )


def _connect(path: Path, *, readonly: bool) -> sqlite3.Connection:
    uri = f"file:{path}?mode={'ro' if readonly else 'rw'}"
    db = sqlite3.connect(uri, uri=True, isolation_level=None, timeout=5.0)
    db.execute("PRAGMA busy_timeout = 5000")
    return db


def _full(e: sqlite3.Error) -> bool:
    code = getattr(e, "sqlite_errorcode", None)
    # A file-size limit or quota shows up as a refused write (IOERR_WRITE), not as SQLITE_FULL.
    return code in (sqlite3.SQLITE_FULL, sqlite3.SQLITE_IOERR_WRITE) or "full" in str(e)


class MissionStore:
    """One robot's mission store. Open with `MissionStore.open`, close with `close()`."""

    def __init__(self, db: sqlite3.Connection, path: Path, robot: str) -> None:
        self._db = db
        self.path = path
        self.robot = robot

    # ---- opening -------------------------------------------------------------------------
    @classmethod
    def open(
        cls, path: str | os.PathLike, robot: str, *, create: bool = True, durable: bool = True
    ) -> MissionStore:
        """Open (or create) a robot's store. `durable=False` skips fsync: only for in-process
        tests, where a simulated kill cannot lose what the OS already holds."""
        path = Path(path)
        if not path.exists():
            if not create:
                raise StoreError(f"mission store {path}: no such file (no mission has run here)")
            cls._create(path, robot)
        cls._validate(path, robot)
        db = _connect(path, readonly=False)
        try:
            db.execute("PRAGMA journal_mode = WAL")
            db.execute(f"PRAGMA synchronous = {'FULL' if durable else 'OFF'}")
            version = db.execute("PRAGMA user_version").fetchone()[0]
            while version < SCHEMA_VERSION:
                with cls._tx(db, path, f"migrating schema {version} -> {version + 1}"):
                    MIGRATIONS[version](db)
                    db.execute(f"PRAGMA user_version = {version + 1}")
                version += 1
        except BaseException:
            db.close()
            raise
        return cls(db, path, robot)

    @staticmethod
    def _create(path: Path, robot: str) -> None:
        # Build the new file beside its final name and rename it in: a kill during creation
        # leaves no half file that a later start would have to refuse.
        tmp = path.with_name(path.name + ".new")
        tmp.unlink(missing_ok=True)
        path.parent.mkdir(parents=True, exist_ok=True)
        db = sqlite3.connect(tmp, isolation_level=None)
        try:
            db.executescript(_SCHEMA_V1)
            db.execute("INSERT INTO meta VALUES ('robot', ?)", (robot,))
            _migrate_1_to_2(db)
            db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        except sqlite3.Error as e:
            db.close()
            tmp.unlink(missing_ok=True)
            why = "disk full" if _full(e) else str(e)
            raise StoreError(f"mission store {path}: cannot create ({why})") from None
        db.close()
        os.replace(tmp, path)
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

    @staticmethod
    def _validate(path: Path, robot: str) -> None:
        """Check an existing file without changing it: a bad file is left exactly as it is."""
        _check_header(path)
        wal, shm = path.with_name(path.name + "-wal"), path.with_name(path.name + "-shm")
        if not (wal.exists() or shm.exists()):
            MissionStore._validate_ro(path, robot)
            return
        # A writer was killed: its last commits are in the WAL. Reading them writes (a
        # read-write connection replays the WAL; even a read-only one updates the -shm
        # index), so judge a copy of the file and its WAL in a scratch directory: the file,
        # its -wal and its -shm stay byte for byte; the real open replays it once it passed.
        with tempfile.TemporaryDirectory(prefix="bw-store-check-") as scratch:
            copy = Path(scratch) / path.name
            try:
                shutil.copyfile(path, copy)
                if wal.exists():
                    shutil.copyfile(wal, copy.with_name(copy.name + "-wal"))
            except OSError as e:
                raise StoreError(f"mission store {path}: cannot check its WAL ({e})") from None
            try:
                db = _connect(copy, readonly=False)
                db.execute("SELECT count(*) FROM sqlite_master").fetchone()
                db.close()
            except sqlite3.Error as e:
                raise StoreError(f"mission store {path}: cannot replay its WAL ({e})") from None
            MissionStore._validate_ro(copy, robot, shown=path)

    @staticmethod
    def _validate_ro(path: Path, robot: str, shown: Path | None = None) -> None:
        """Check `path` read-only; errors name `shown` (the real file when `path` is a copy)."""
        real = shown or path
        try:
            db = _connect(path, readonly=True)
        except sqlite3.Error as e:
            raise StoreError(f"mission store {real}: cannot open ({e})") from None
        try:
            version = db.execute("PRAGMA user_version").fetchone()[0]
            if version > SCHEMA_VERSION:
                raise StoreError(
                    f"mission store {real}: schema version {version} is newer than this "
                    f"brickwork ({SCHEMA_VERSION}); upgrade brickwork or move the file away"
                )
            check = db.execute("PRAGMA quick_check").fetchall()
            if check != [("ok",)]:
                why = " ".join(str(check[0][0]).split())
                raise StoreError(f"mission store {real}: corrupt ({why})")
            row = db.execute("SELECT value FROM meta WHERE key = 'robot'").fetchone()
            if row is None or row[0] != robot:
                owner = row[0] if row else "nobody"
                raise StoreError(f"mission store {real}: belongs to robot {owner!r}, not {robot!r}")
        except sqlite3.Error as e:
            raise StoreError(f"mission store {real}: corrupt ({e})") from None
        finally:
            db.close()

    @staticmethod
    @contextlib.contextmanager
    def _tx(db: sqlite3.Connection, path: Path, what: str):
        try:
            if not db.in_transaction:
                db.execute("BEGIN IMMEDIATE")
            yield
            db.execute("COMMIT")
        except sqlite3.Error as e:
            with contextlib.suppress(sqlite3.Error):
                db.execute("ROLLBACK")
            if _full(e):
                raise StoreError(
                    f"mission store {path}: disk full while {what}; the last committed state is kept"
                ) from None
            raise StoreError(f"mission store {path}: write failed while {what} ({e})") from None

    def close(self) -> None:
        self._db.close()

    # ---- reading -------------------------------------------------------------------------
    def load(self) -> MachineRecord | None:
        row = self._db.execute(
            "SELECT state, action, ctx, seq FROM machine WHERE id = 1"
        ).fetchone()
        return None if row is None else MachineRecord(row[0], row[1], json.loads(row[2]), row[3])

    def bricks(self) -> list[Brick]:
        rows = self._db.execute(
            "SELECT id, key, type, colour, status, pose, pose_source, bin, level, slot, attempts, "
            "confidence FROM bricks ORDER BY id"
        ).fetchall()
        return [
            Brick(
                id=r[0], key=r[1], type=r[2], colour=r[3], status=r[4],
                pose=tuple(json.loads(r[5])) if r[5] else None, pose_source=r[6],
                bin=r[7], level=r[8], slot=r[9], attempts=r[10], confidence=r[11],
            )
            for r in rows
        ]  # fmt: skip

    def transitions(self) -> list[Transition]:
        rows = self._db.execute("SELECT seq, t, source, event, dest FROM transitions ORDER BY seq")
        return [Transition(*r) for r in rows]

    def info(self) -> StoreInfo:
        version = self._db.execute("PRAGMA user_version").fetchone()[0]
        return StoreInfo(str(self.path), self.robot, version, self.load(), self.bricks())

    # ---- writing -------------------------------------------------------------------------
    def commit(
        self,
        *,
        state: str,
        action: str | None,
        ctx: dict,
        bricks: Iterable[Brick],
        source: str,
        event: str,
        t: float,
    ) -> int:
        """Write the new machine state, its context, the brick changes and the transition."""
        with self._tx(self._db, self.path, f"committing state {state}"):
            row = self._db.execute("SELECT seq FROM machine WHERE id = 1").fetchone()
            seq = (row[0] if row else 0) + 1
            for b in bricks:
                d = asdict(b)
                d["pose"] = json.dumps(list(b.pose)) if b.pose is not None else None
                self._db.execute(
                    "INSERT INTO bricks (id, key, type, colour, status, pose, pose_source, bin, "
                    "level, slot, attempts, confidence) VALUES (:id, :key, :type, :colour, :status, "
                    ":pose, :pose_source, :bin, :level, :slot, :attempts, :confidence) "
                    "ON CONFLICT(id) DO UPDATE SET status=:status, pose=:pose, "
                    "pose_source=:pose_source, bin=:bin, level=:level, slot=:slot, "
                    "attempts=:attempts, confidence=:confidence",
                    d,
                )
            self._db.execute(
                "INSERT INTO machine (id, state, action, ctx, seq) VALUES (1, ?, ?, ?, ?) "
                "ON CONFLICT(id) DO UPDATE SET state=excluded.state, action=excluded.action, "
                "ctx=excluded.ctx, seq=excluded.seq",
                (state, action, json.dumps(ctx, sort_keys=True), seq),
            )
            self._db.execute(
                "INSERT INTO transitions (seq, t, source, event, dest) VALUES (?, ?, ?, ?, ?)",
                (seq, t, source, event, state),
            )
        return seq


def read_info(path: str | os.PathLike, robot: str) -> StoreInfo:
    """Read a store for display without creating, migrating or changing it."""
    path = Path(path)
    if not path.exists():
        raise StoreError(f"mission store {path}: no such file (no mission has run here)")
    MissionStore._validate(path, robot)
    db = _connect(path, readonly=True)
    try:
        store = MissionStore(db, path, robot)
        if db.execute("PRAGMA user_version").fetchone()[0] < SCHEMA_VERSION:
            raise StoreError(
                f"mission store {path}: old schema; run the machine once to migrate it"
            )
        return store.info()
    finally:
        db.close()


def read_transitions(path: str | os.PathLike, robot: str) -> list[Transition]:
    """The transition log, read-only (for the timeline picture)."""
    path = Path(path)
    read_info(path, robot)  # validates: a bad file is refused, not changed
    db = _connect(path, readonly=True)
    try:
        return MissionStore(db, path, robot).transitions()
    finally:
        db.close()
