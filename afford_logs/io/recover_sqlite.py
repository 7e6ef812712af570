"""Read the rows of a damaged rosbag2 ``.db3`` page by page, without SQLite.

SQLite refuses a database file that was cut short or has a damaged page ("database disk
image is malformed"), although most of its pages are fine. The file format is simple and
stable (https://www.sqlite.org/fileformat.html): fixed-size pages; tables are b-trees whose
leaf pages hold the rows as cells (a row's bytes that do not fit continue on a chain of
overflow pages). Here the schema comes from ``sqlite_master`` (page 1), the small tables
(topics, message definitions) from their b-trees, and the messages from *every* leaf page of
the file whose cells look like a ``messages`` row (NULL id, integer topic, integer time, blob):
a cut file loses the interior pages that lead to the leaves written earlier, so the leaves
are found by scanning, not by descent. A row is taken only when its cell and all its
overflow pages are there and parse; every length is checked against the page it is on.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

MAGIC = b"SQLite format 3\x00"
LEAF_TABLE, INTERIOR_TABLE = 0x0D, 0x05


class BadPage(Exception):
    """Bytes that are not what the format says they should be (internal)."""


@dataclass
class Db3Scan:
    """Tables found (name -> root page, column names) and what could not be read."""

    tables: dict[str, tuple[int, list[str]]] = field(default_factory=dict)
    pages: int = 0
    damage: list[str] = field(default_factory=list)


class _Db:
    def __init__(self, buf: Any) -> None:
        if len(buf) < 100 or bytes(buf[:16]) != MAGIC:
            raise BadPage("it does not start with 'SQLite format 3'")
        size = struct.unpack_from(">H", buf, 16)[0]
        self.page_size = 65536 if size == 1 else size
        if self.page_size < 512 or self.page_size & (self.page_size - 1):
            raise BadPage(f"a page size of {self.page_size}")
        self.usable = self.page_size - buf[20]
        if self.usable < 480:
            raise BadPage("too many reserved bytes per page")
        if struct.unpack_from(">I", buf, 56)[0] not in (0, 1):
            raise BadPage("text not in UTF-8")
        self.buf = buf
        self.pages = len(buf) // self.page_size  # a cut last page does not count

    def page(self, number: int) -> bytes:
        if not 1 <= number <= self.pages:
            raise BadPage(f"page {number} is not in the file")
        start = (number - 1) * self.page_size
        return bytes(self.buf[start : start + self.page_size])

    def cells(self, number: int) -> tuple[int, list[int], bytes, int]:
        """(page type, cell offsets, page bytes, right-most child) of a b-tree page."""
        data = self.page(number)
        head = 100 if number == 1 else 0
        kind = data[head]
        if kind not in (LEAF_TABLE, INTERIOR_TABLE, 0x0A, 0x02):
            raise BadPage(f"page {number} is not a b-tree page")
        count = struct.unpack_from(">H", data, head + 3)[0]
        ptrs = head + (8 if kind in (LEAF_TABLE, 0x0A) else 12)
        if ptrs + 2 * count > self.usable:
            raise BadPage(f"page {number} claims {count} cells")
        offsets = list(struct.unpack_from(f">{count}H", data, ptrs))
        right = struct.unpack_from(">I", data, head + 8)[0] if kind in (INTERIOR_TABLE, 2) else 0
        return kind, offsets, data, right

    def payload(self, data: bytes, at: int) -> tuple[int, bytes]:
        """(rowid, record bytes) of the leaf-table cell at ``at``, overflow pages followed."""
        size, at = _varint(data, at, self.usable)
        rowid, at = _varint(data, at, self.usable)
        x = self.usable - 35
        if size <= x:
            if at + size > self.usable:
                raise BadPage("a cell runs past its page")
            return rowid, data[at : at + size]
        m = ((self.usable - 12) * 32 // 255) - 23
        k = m + (size - m) % (self.usable - 4)
        local = k if k <= x else m
        if at + local + 4 > self.usable:
            raise BadPage("a cell runs past its page")
        parts = [data[at : at + local]]
        got = local
        nxt = struct.unpack_from(">I", data, at + local)[0]
        seen = set()
        while got < size:
            if nxt in seen or len(seen) > size // (self.usable - 4) + 1:
                raise BadPage("an overflow chain that loops")
            seen.add(nxt)
            page = self.page(nxt)  # BadPage when the chain leads past the end of the file
            take = min(size - got, self.usable - 4)
            parts.append(page[4 : 4 + take])
            got += take
            nxt = struct.unpack_from(">I", page, 0)[0]
        return rowid, b"".join(parts)

    def table_rows(self, root: int, scan: Db3Scan) -> Iterator[tuple[int, list[Any]]]:
        """The rows of the table b-tree at ``root``, depth first; unreadable parts skipped."""
        stack, seen = [root], set()
        while stack:
            number = stack.pop()
            if number in seen:
                continue
            seen.add(number)
            try:
                kind, offsets, data, right = self.cells(number)
                if kind == INTERIOR_TABLE:
                    children = [struct.unpack_from(">I", data, o)[0] for o in offsets]
                    stack.extend(reversed([*children, right]))
                    continue
                if kind != LEAF_TABLE:
                    continue
                for offset in offsets:
                    rowid, record = self.payload(data, offset)
                    yield rowid, _record(record)
            except BadPage as err:
                scan.damage.append(str(err))


def _varint(data: bytes, at: int, end: int) -> tuple[int, int]:
    value = 0
    for i in range(9):
        if at + i >= end:
            raise BadPage("a varint runs past its page")
        byte = data[at + i]
        if i == 8:
            return (value << 8) | byte, at + 9
        value = (value << 7) | (byte & 0x7F)
        if byte < 0x80:
            return value, at + i + 1
    raise AssertionError("unreachable")


_INT_SIZES = {1: 1, 2: 2, 3: 3, 4: 4, 5: 6, 6: 8}


def _record(record: bytes) -> list[Any]:
    """The column values of one record (NULL, int, float, bytes or str)."""
    head_size, at = _varint(record, 0, len(record))
    if head_size > len(record):
        raise BadPage("a record header longer than its record")
    types = []
    while at < head_size:
        serial, at = _varint(record, at, head_size)
        types.append(serial)
    values: list[Any] = []
    at = head_size
    for serial in types:
        if serial in (0, 8, 9):
            values.append(None if serial == 0 else serial - 8)
            continue
        n = _INT_SIZES.get(serial, 8 if serial == 7 else (serial - 12) // 2)
        if serial in (10, 11) or at + n > len(record):
            raise BadPage("a record value runs past its record")
        raw = record[at : at + n]
        at += n
        if serial in _INT_SIZES:
            values.append(int.from_bytes(raw, "big", signed=True))
        elif serial == 7:
            values.append(struct.unpack(">d", raw)[0])
        elif serial % 2 == 0:
            values.append(raw)
        else:
            try:
                values.append(raw.decode())
            except UnicodeDecodeError:
                raise BadPage("text that is not UTF-8") from None
    return values


_COLUMN = re.compile(r"\(\s*(.*)\)\s*$", re.S)


def _columns(sql: str) -> list[str]:
    match = _COLUMN.search(sql or "")
    if not match:
        return []
    return [part.strip().split()[0] for part in match.group(1).split(",") if part.strip()]


def read_tables(buf: Any, scan: Db3Scan) -> dict[str, list[dict[str, Any]]]:
    """The small tables (topics, message_definitions, schema, metadata) as rows of dicts.

    Raises:
        BadPage: not an SQLite database, or ``sqlite_master`` cannot be read.
    """
    db = _Db(buf)
    scan.pages = db.pages
    for _, values in db.table_rows(1, scan):
        if len(values) >= 5 and values[0] == "table" and isinstance(values[3], int):
            scan.tables[str(values[1])] = (values[3], _columns(str(values[4])))
    if "messages" not in scan.tables:
        raise BadPage("its schema has no messages table")
    out: dict[str, list[dict[str, Any]]] = {}
    for name in ("topics", "message_definitions", "schema", "metadata"):
        if name not in scan.tables:
            continue
        root, columns = scan.tables[name]
        rows = []
        for rowid, values in db.table_rows(root, scan):
            row = dict(zip(columns, values, strict=False))
            if columns and columns[0] == "id" and row.get("id") is None:
                row["id"] = rowid  # INTEGER PRIMARY KEY: the rowid
            rows.append(row)
        out[name] = rows
    return out


def scan_messages(buf: Any, scan: Db3Scan) -> Iterator[tuple[int, int, int, bytes]]:
    """Yield ``(id, topic_id, timestamp, data)`` of every complete ``messages`` row, by id.

    Every leaf page of the file is looked at (see the module docstring); rows found twice
    (a stale copy on a free page) count once. The rows are sorted by id at the end, which
    holds only their positions, not their data.
    """
    db = _Db(buf)
    found: dict[int, tuple[int, int]] = {}  # id -> (page, cell offset)
    for number in range(1, db.pages + 1):
        try:
            kind, offsets, data, _ = db.cells(number)
        except BadPage:
            continue  # an interior, overflow, free or damaged page
        if kind != LEAF_TABLE:
            continue
        for offset in offsets:
            try:
                rowid, record = db.payload(data, offset)
                values = _record(record)
            except BadPage:
                continue  # cut overflow chain or a damaged cell: this row is lost
            if _is_message(values) and rowid not in found:
                found[rowid] = (number, offset)
    for rowid in sorted(found):
        number, offset = found[rowid]
        _, record = db.payload(db.page(number), offset)
        _, topic_id, timestamp, data_bytes = _record(record)
        yield rowid, topic_id, timestamp, data_bytes


def _is_message(values: list[Any]) -> bool:
    return (
        len(values) == 4
        and values[0] is None
        and isinstance(values[1], int)
        and isinstance(values[2], int)
        and isinstance(values[3], bytes)
    )
