"""A durable journal of pending SPARQL updates, for a remote store that may be unreachable.

The journal is a directory holding ``journal.log``, an append-only file of JSON lines,
``snapshot.nq``, the last copy of the map read from the server (N-Quads, its first line a
comment naming the last entry it includes), and ``journal.id``, the journal's own id. Every line is
written with ``fsync`` before ``append`` or ``mark_done`` returns, so an acknowledged entry
survives a crash of the process (and of the machine). A line cut short by a crash (the
last one) is ignored; a damaged line elsewhere is an error.

Lines (each carries ``crc``, the CRC-32 of its other fields):

- ``{"op": "update", "seq": N, "id": UUID, "time": T, "update": TEXT}``: an update to send;
- ``{"op": "done", "seq": N}``: entry ``N`` reached the server;
- ``{"op": "rejected", "seq": N, "message": TEXT}``: the server refused entry ``N`` (it is
  kept in the file, never retried, listed by ``rejected()``).

Entries are sent in ``seq`` order, each once: ``replay`` stops at the first entry that
cannot be sent (server unreachable) and resumes there next time. That an entry is sent
*at most* once even across a crash between sending it and writing ``done`` is the sender's
part (``knowledge._store.JournaledBackend`` writes a marker in the same server transaction
and checks for it before re-sending). ``compact`` rewrites the file without settled entries.

One process at a time: the directory is locked (``fcntl``) while a journal is open.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import threading
import time
import uuid
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from articulation.errors import InvalidInputError, StoreError

__all__ = ["JournalEntry", "UpdateJournal"]

JOURNAL_FILE = "journal.log"
SNAPSHOT_FILE = "snapshot.nq"
LOCK_FILE = "journal.lock"
ID_FILE = "journal.id"


@dataclass(frozen=True, slots=True, eq=False)
class JournalEntry:
    """One queued update.

    Attributes
    ----------
    seq : position in the journal (1, 2, ...), the order of sending.
    id : a UUID (hex) naming the entry on the server (its marker).
    update : the SPARQL 1.1 Update text.
    time : when it was queued, seconds since the epoch.
    """

    seq: int
    id: str
    update: str
    time: float


def _crc(fields: dict[str, Any]) -> int:
    return zlib.crc32(json.dumps(fields, sort_keys=True, ensure_ascii=False).encode("utf-8"))


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class UpdateJournal:
    """An append-only, fsync'ed journal of SPARQL updates waiting for a server.

    Parameters
    ----------
    directory : where the journal lives (created if missing).

    Raises
    ------
    StoreError
        The directory is locked by another process, unreadable, or the journal is damaged
        (a bad line that is not the last one).
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            self._lock_fd = os.open(self.directory / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise StoreError(f"cannot open the update journal in {self.directory}: {exc}") from exc
        try:
            fcntl.flock(self._lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(self._lock_fd)
            raise StoreError(
                f"the update journal {self.directory} is in use by another process "
                "(one journal per map user; give each robot its own)"
            ) from exc
        self.id = self._journal_id()
        self._mutex = threading.RLock()
        self._pending: dict[int, JournalEntry] = {}
        self._rejected: list[tuple[JournalEntry, str]] = []
        self._settled = 0
        self._next = 1
        self._path = self.directory / JOURNAL_FILE
        self._read()
        self._file = open(self._path, "ab")  # noqa: SIM115 (held open; closed by close())

    def _journal_id(self) -> str:
        """This journal's own id (a UUID kept in the directory), naming its markers."""
        path = self.directory / ID_FILE
        try:
            text = path.read_text(encoding="ascii").strip()
        except FileNotFoundError:
            text = ""
        except (OSError, UnicodeError) as exc:
            raise StoreError(f"cannot read the journal id {path}: {exc}") from exc
        if len(text) == 32 and all(c in "0123456789abcdef" for c in text):
            return text
        text = uuid.uuid4().hex
        tmp = path.with_suffix(".tmp")
        with open(tmp, "w", encoding="ascii") as f:
            f.write(text + "\n")
            f.flush()
            os.fsync(f.fileno())
        tmp.replace(path)
        _fsync_dir(self.directory)
        return text

    # reading --------------------------------------------------------------------------------
    def _read(self) -> None:
        try:
            raw = self._path.read_bytes()
        except FileNotFoundError:
            return
        except OSError as exc:
            raise StoreError(f"cannot read the update journal {self._path}: {exc}") from exc
        *whole, tail = raw.split(b"\n")  # ``tail``: bytes after the last newline
        good = 0  # length of the valid prefix
        for n, line in enumerate(whole):
            rec = self._parse(line) if line else None
            if rec is None and line:
                if n == len(whole) - 1 and not tail:
                    break  # the last line, damaged by a crash while it was written
                raise StoreError(
                    f"the update journal {self._path} is damaged at line {n + 1} "
                    "(not the last line, so not a torn write); move it aside to recover"
                )
            if rec is not None:
                self._apply_record(rec)
            good += len(line) + 1
        if good < len(raw):
            # a torn tail was never acknowledged: drop it, so new lines start cleanly
            with open(self._path, "r+b") as f:
                f.truncate(good)
                f.flush()
                os.fsync(f.fileno())

    @staticmethod
    def _parse(line: bytes) -> dict[str, Any] | None:
        try:
            rec = json.loads(line)
        except ValueError:
            return None
        if not isinstance(rec, dict) or "crc" not in rec:
            return None
        crc = rec.pop("crc")
        if crc != _crc(rec):
            return None
        return rec

    def _apply_record(self, rec: dict[str, Any]) -> None:
        op, seq = rec.get("op"), int(rec.get("seq", 0))
        if op == "update":
            self._pending[seq] = JournalEntry(
                seq, str(rec["id"]), str(rec["update"]), float(rec["time"])
            )
            self._next = max(self._next, seq + 1)
        elif op in ("done", "rejected"):
            entry = self._pending.pop(seq, None)
            if entry is not None:
                self._settled += 1
                if op == "rejected":
                    self._rejected.append((entry, str(rec.get("message", ""))))
        else:
            raise StoreError(f"the update journal {self._path} holds an unknown record {op!r}")

    # writing --------------------------------------------------------------------------------
    def _write(self, rec: dict[str, Any]) -> None:
        line = json.dumps({**rec, "crc": _crc(rec)}, ensure_ascii=False).encode("utf-8") + b"\n"
        try:
            self._file.write(line)
            self._file.flush()
            os.fsync(self._file.fileno())
        except OSError as exc:
            raise StoreError(f"cannot write the update journal {self._path}: {exc}") from exc

    def append(self, update: str) -> JournalEntry:
        """Queue ``update``; returns once it is on disk (fsync)."""
        if not isinstance(update, str) or not update.strip():
            raise InvalidInputError("a journal entry needs a non-empty SPARQL update text")
        with self._mutex:
            entry = JournalEntry(self._next, uuid.uuid4().hex, update, time.time())
            self._write(
                {
                    "op": "update",
                    "seq": entry.seq,
                    "id": entry.id,
                    "time": entry.time,
                    "update": update,
                }
            )
            self._pending[entry.seq] = entry
            self._next += 1
            return entry

    def mark_done(self, seq: int) -> None:
        """Entry ``seq`` reached the server (on disk before this returns)."""
        with self._mutex:
            if seq in self._pending:
                self._write({"op": "done", "seq": seq})
                del self._pending[seq]
                self._settled += 1

    def mark_rejected(self, seq: int, message: str) -> None:
        """The server refused entry ``seq``: it is settled and never retried."""
        with self._mutex:
            entry = self._pending.pop(seq, None)
            if entry is not None:
                self._write({"op": "rejected", "seq": seq, "message": message})
                self._rejected.append((entry, message))
                self._settled += 1

    # queries --------------------------------------------------------------------------------
    def pending(self) -> list[JournalEntry]:
        """Entries not yet sent, in order."""
        with self._mutex:
            return [self._pending[s] for s in sorted(self._pending)]

    def has_pending(self) -> bool:
        return bool(self._pending)

    def rejected(self) -> list[tuple[JournalEntry, str]]:
        """Entries the server refused, with its message."""
        with self._mutex:
            return list(self._rejected)

    # replay ---------------------------------------------------------------------------------
    def replay(
        self,
        send: Callable[[JournalEntry], None],
        *,
        unavailable: type[BaseException] | tuple[type[BaseException], ...] = (),
        refused: type[BaseException] | tuple[type[BaseException], ...] = (),
    ) -> int:
        """Send pending entries in order with ``send``; the number settled.

        An exception of a type in ``unavailable`` stops the replay (the entry stays
        pending, to be sent again); one in ``refused`` marks the entry rejected and goes
        on. Any other exception propagates (the entry stays pending).
        """
        n = 0
        with self._mutex:
            for entry in self.pending():
                try:
                    send(entry)
                except unavailable:
                    break
                except refused as exc:
                    self.mark_rejected(entry.seq, str(exc))
                else:
                    self.mark_done(entry.seq)
                n += 1
        return n

    def compact(self) -> None:
        """Rewrite the file with the pending and rejected entries only (atomically)."""
        with self._mutex:
            if not self._settled:
                return
            tmp = self._path.with_suffix(".tmp")
            with open(tmp, "wb") as f:
                for entry, message in self._rejected:
                    for rec in (
                        {
                            "op": "update",
                            "seq": entry.seq,
                            "id": entry.id,
                            "time": entry.time,
                            "update": entry.update,
                        },
                        {"op": "rejected", "seq": entry.seq, "message": message},
                    ):
                        f.write(
                            json.dumps({**rec, "crc": _crc(rec)}, ensure_ascii=False).encode()
                            + b"\n"
                        )
                for entry in self.pending():
                    rec = {
                        "op": "update",
                        "seq": entry.seq,
                        "id": entry.id,
                        "time": entry.time,
                        "update": entry.update,
                    }
                    f.write(
                        json.dumps({**rec, "crc": _crc(rec)}, ensure_ascii=False).encode() + b"\n"
                    )
                f.flush()
                os.fsync(f.fileno())
            self._file.close()
            tmp.replace(self._path)
            _fsync_dir(self.directory)
            self._file = open(self._path, "ab")  # noqa: SIM115
            self._settled = 0

    # snapshot -------------------------------------------------------------------------------
    @property
    def last_seq(self) -> int:
        """The ``seq`` of the newest entry ever appended (0 if none)."""
        return self._next - 1

    def save_snapshot(self, nquads: bytes, seq: int) -> None:
        """Keep ``nquads`` as the last copy of the map, holding the effect of every entry up
        to ``seq`` (atomically replaced)."""
        path = self.directory / SNAPSHOT_FILE
        tmp = path.with_suffix(".tmp")
        try:
            with open(tmp, "wb") as f:
                f.write(f"# artimap-journal-seq {int(seq)}\n".encode())
                f.write(nquads)
                f.flush()
                os.fsync(f.fileno())
            tmp.replace(path)
            _fsync_dir(self.directory)
        except OSError as exc:
            raise StoreError(f"cannot write the map snapshot {path}: {exc}") from exc

    def load_snapshot(self) -> tuple[bytes, int] | None:
        """The last saved copy of the map (N-Quads) and the ``seq`` it includes, or ``None``."""
        try:
            data = (self.directory / SNAPSHOT_FILE).read_bytes()
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise StoreError(f"cannot read the map snapshot in {self.directory}: {exc}") from exc
        head, _, _ = data.partition(b"\n")
        prefix = b"# artimap-journal-seq "
        if not head.startswith(prefix) or not head[len(prefix) :].strip().isdigit():
            raise StoreError(f"the map snapshot in {self.directory} has no journal position")
        return data, int(head[len(prefix) :])

    def close(self) -> None:
        """Close the file and release the directory's lock."""
        with self._mutex:
            if self._lock_fd < 0:
                return
            with contextlib.suppress(OSError):
                self._file.close()
            with contextlib.suppress(OSError):
                fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
                os.close(self._lock_fd)
            self._lock_fd = -1
