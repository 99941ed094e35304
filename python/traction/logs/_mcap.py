"""A lean MCAP reader for bulk decoding: raw messages of chosen topics, chunk by chunk.

``rosbags`` reads MCAP one message at a time through several Python layers (a heap
merge, sized reads, a message object); at 1 M messages that costs more than decoding
them. This reader walks the file's records once, decompresses each chunk (zstd,
lz4 or none), and yields the raw CDR of the wanted channels in batches, so the
caller decodes a batch in bulk and drops it: memory is bounded by one batch (plus the
decompressed chunk), not by the bag.

It handles only what a well-formed file has: magic, records, chunks, a data-end or
footer record. Anything else (bad magic, a truncated record, an unknown compression)
raises :class:`McapFormatError` so that the caller falls back to ``rosbags`` (which
gives the error message). Messages are yielded in file order (within a chunk, in the
order written); the log layer sorts stamps itself.

Spec: https://mcap.dev/spec (records used: Schema 0x03, Channel 0x04, Message 0x05,
Chunk 0x06, DataEnd 0x0F, Footer 0x02).
"""

from __future__ import annotations

import mmap
import struct
from collections.abc import Iterator
from pathlib import Path

import numpy as np

__all__ = ["McapFormatError", "McapWriter", "iter_batches", "write_mcap"]

MAGIC = b"\x89MCAP0\r\n"
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_DATA_END = (
    0x02,
    0x03,
    0x04,
    0x05,
    0x06,
    0x0F,
)
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, crc
#: Messages per yielded batch (all topics together).
BATCH = 65_536


class McapFormatError(ValueError):
    """The file is not an MCAP file this reader handles (use rosbags instead)."""


def _string(buf, off: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, off)
    off += 4
    if off + n > len(buf):
        raise McapFormatError("string past the end of its record")
    return bytes(buf[off : off + n]).decode("utf-8", errors="replace"), off + n


def _decompress(kind: str, data: bytes, size: int) -> bytes:
    if kind == "":
        return data
    if kind == "zstd":
        try:
            from compression import zstd  # type: ignore[import-not-found]
        except ImportError:
            try:
                from backports import zstd  # type: ignore[no-redef]
            except ImportError:
                import zstandard

                return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        return zstd.decompress(data)
    if kind == "lz4":
        from lz4.frame import decompress

        return decompress(data)
    raise McapFormatError(f"unsupported chunk compression {kind!r}")


class _State:
    def __init__(self, topics: set[str]):
        self.topics = topics
        self.wanted: dict[int, str] = {}  # channel id -> topic
        self.batch: dict[str, list[bytes]] = {}
        self.stamps: dict[str, list[int]] = {}
        self.count = 0
        self.limit = BATCH

    def channel(self, buf, off: int, end: int) -> None:
        (cid,) = _U16.unpack_from(buf, off)
        topic, _ = _string(buf, off + 4)
        if topic in self.topics:
            self.wanted[cid] = topic
            self.batch.setdefault(topic, [])
            self.stamps.setdefault(topic, [])

    def take(self) -> tuple[dict[str, list[bytes]], dict[str, np.ndarray]]:
        raws = {k: v for k, v in self.batch.items() if v}
        st = {k: np.asarray(self.stamps[k], dtype=np.int64) for k in raws}
        for k in self.batch:  # in place: a record walk holds these dicts
            self.batch[k] = []
            self.stamps[k] = []
        self.count = 0
        return raws, st


def _records(buf, start: int, end: int, state: _State, in_chunk: bool):
    """Walk records in buf[start:end]; yields chunk payload offsets (top level only)."""
    off = start
    rec = _REC.unpack_from
    msg = _MSG.unpack_from
    wanted = state.wanted
    batch = state.batch
    stamps = state.stamps
    while off < end:
        if off + 9 > end:
            raise McapFormatError(f"truncated record header at byte {off}")
        op, length = rec(buf, off)
        body = off + 9
        nxt = body + length
        if nxt > end:
            raise McapFormatError(f"truncated record (opcode {op:#x}) at byte {off}")
        if op == _OP_MESSAGE:
            cid, _seq, log_time, _pub = msg(buf, body)
            topic = wanted.get(cid)
            if topic is not None:
                batch[topic].append(bytes(buf[body + 22 : nxt]))
                stamps[topic].append(log_time)
                state.count += 1
                if in_chunk and state.count >= state.limit:
                    yield 0, 0  # a full batch: the caller takes it
        elif op == _OP_CHANNEL:
            state.channel(buf, body, nxt)
        elif op == _OP_CHUNK and not in_chunk:
            yield body, nxt
        elif op in (_OP_DATA_END, _OP_FOOTER) and not in_chunk:
            return
        off = nxt
    if not in_chunk:
        raise McapFormatError("no data-end or footer record: the file is truncated")


_PAGE = mmap.PAGESIZE


def _drop(mm: mmap.mmap, start: int, end: int) -> None:
    """Unmap the pages of buf[start:end] once read (they stay in the page cache): the
    resident memory of the process stays one chunk, not the file."""
    lo = (start // _PAGE) * _PAGE
    if end > lo and hasattr(mm, "madvise") and hasattr(mmap, "MADV_DONTNEED"):
        try:
            mm.madvise(mmap.MADV_DONTNEED, lo, end - lo)
        except (OSError, ValueError):  # pragma: no cover - advisory only
            pass


def _open_mapped(path: str | Path) -> mmap.mmap:
    """The MCAP file at ``path`` mapped read-only — mapped, not read: resident memory
    is what the reader touches, one chunk at a time, not the file. Raises
    :class:`McapFormatError` for a bad magic."""
    p = Path(path)
    with p.open("rb") as f:
        if p.stat().st_size < len(MAGIC) or f.read(len(MAGIC)) != MAGIC:
            raise McapFormatError("not an MCAP file (bad magic)")
        return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)


def check(path: str | Path) -> None:
    """Walk the top-level records of an MCAP file (chunk headers, not their contents):
    raises :class:`McapFormatError` for what :func:`iter_batches` would stop at midway
    (a truncated file, no data-end/footer record, an unsupported chunk compression), so
    that a caller streaming the batches can choose another reader before the first."""
    mm = _open_mapped(path)
    buf = memoryview(mm)
    try:
        off, end = 8, len(buf)
        while True:
            if off + 9 > end:
                raise McapFormatError(f"truncated record header at byte {off}")
            op, length = _REC.unpack_from(buf, off)
            body, nxt = off + 9, off + 9 + length
            if nxt > end:
                raise McapFormatError(f"truncated record (opcode {op:#x}) at byte {off}")
            if op == _OP_CHUNK:
                kind, o2 = _string(buf, body + _CHUNK_HEAD.size)
                if kind not in ("", "zstd", "lz4"):
                    raise McapFormatError(f"unsupported chunk compression {kind!r}")
                (rlen,) = struct.unpack_from("<Q", buf, o2)
                if o2 + 8 + rlen > nxt:
                    raise McapFormatError("chunk records past the end of the chunk")
            elif op in (_OP_DATA_END, _OP_FOOTER):
                return
            off = nxt
    except struct.error as err:
        raise McapFormatError(f"truncated record: {err}") from None
    finally:
        try:
            buf.release()
            mm.close()
        except BufferError:
            pass


def iter_batches(
    path: str | Path, topics: set[str], batch: int = BATCH
) -> Iterator[tuple[dict[str, list[bytes]], dict[str, np.ndarray]]]:
    """Yield ``(raws, log_times_ns)`` per topic in batches of at most ``batch`` messages
    (default :data:`BATCH`).

    Raises
    ------
    McapFormatError
        Not an MCAP file, truncated, or a feature this reader does not handle. Raised
        before anything is yielded only for a bad magic; a truncation is found when it
        is reached (the caller then discards what it got and falls back).
    """
    mm = _open_mapped(path)
    buf = memoryview(mm)
    try:
        state = _State(set(topics))
        state.limit = max(int(batch), 1)
        walk = _records(buf, 8, len(buf), state, in_chunk=False)
        dropped = 0
        for cbody, cend in walk:
            if state.count >= state.limit:
                yield state.take()
            _start, _end, size, _crc = _CHUNK_HEAD.unpack_from(buf, cbody)
            kind, off = _string(buf, cbody + _CHUNK_HEAD.size)
            (rlen,) = struct.unpack_from("<Q", buf, off)
            off += 8
            if off + rlen > cend:
                raise McapFormatError("chunk records past the end of the chunk")
            raw = _decompress(kind, bytes(buf[off : off + rlen]), size)
            if len(raw) != size:
                raise McapFormatError("chunk decompressed to the wrong size")
            _drop(mm, dropped, cend)  # this chunk and the records before it
            dropped = cend
            cbuf = memoryview(raw)
            for _ in _records(cbuf, 0, len(cbuf), state, in_chunk=True):
                yield state.take()
        walk.close()
        if state.count:
            yield state.take()
    finally:
        try:
            buf.release()
            mm.close()
        except BufferError:  # a view still alive: the map closes when it is collected
            pass


# --------------------------------------------------------------------------- writing
_OP_HEADER, _OP_MESSAGE_INDEX, _OP_CHUNK_INDEX = 0x01, 0x07, 0x08
_OP_STATISTICS, _OP_METADATA, _OP_METADATA_INDEX, _OP_SUMMARY_OFFSET = 0x0B, 0x0C, 0x0D, 0x0E


def _s(x: str) -> bytes:
    b = x.encode("utf-8")
    return struct.pack("<I", len(b)) + b


def _map(d: dict[str, str]) -> bytes:
    body = b"".join(_s(k) + _s(v) for k, v in sorted(d.items()))
    return struct.pack("<I", len(body)) + body


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _compressor():
    try:
        from compression import zstd  # type: ignore[import-not-found]

        return zstd.compress
    except ImportError:
        try:
            from backports import zstd  # type: ignore[no-redef]

            return zstd.compress
        except ImportError:  # pragma: no cover
            import zstandard

            return zstandard.ZstdCompressor().compress


_HEAD = np.dtype(
    [("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("seq", "<u4"), ("lt", "<u8"), ("pt", "<u8")]
)


class McapWriter:
    """Write an indexed, zstd-chunked MCAP file incrementally (one schema, fixed-size
    messages per channel), with bounded memory: messages are given in time-ordered
    batches (:meth:`add`) and written a chunk at a time.

    Parameters
    ----------
    path : path
    schema : (name, encoding, data)
        The one schema (id 1), e.g. ``("traction_msgs/msg/WheelSlip", "ros2msg", defn)``.
    channels : list of (topic, message_encoding, metadata)
        Channel ids 1, 2, ... in this order, all with the schema.
    metadata : list of (name, dict)
        Written after the messages (at :meth:`close`).
    chunk_messages : int
        Messages per chunk.

    The file is the same, byte for byte, however the messages are split into batches:
    a chunk holds the next ``chunk_messages`` messages in (time, channel) order. It has
    the summary section (schema, channels, statistics, chunk indexes, metadata index)
    and a message index per chunk, so readers seek by time. Kept in memory: the
    messages not yet in a chunk (fewer than ``chunk_messages`` after each batch) and
    one chunk index record per chunk.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        schema: tuple[str, str, bytes],
        channels: list[tuple[str, str, dict[str, str]]],
        metadata: list[tuple[str, dict[str, str]]] = (),  # type: ignore[assignment]
        profile: str = "ros2",
        library: str = "traction",
        chunk_messages: int = 20_000,
    ):
        self.path = Path(path)
        self._compress = _compressor()
        self._nch = len(channels)
        self._metadata = list(metadata)
        self._chunk_messages = int(chunk_messages)
        sname, senc, sdata = schema
        self._schema_rec = _record(
            _OP_SCHEMA,
            struct.pack("<H", 1) + _s(sname) + _s(senc) + struct.pack("<I", len(sdata)),
        ) + bytes(sdata)
        self._ch_recs = [
            _record(_OP_CHANNEL, struct.pack("<HH", c + 1, 1) + _s(topic) + _s(enc) + _map(meta))
            for c, (topic, enc, meta) in enumerate(channels)
        ]
        self._f = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        self._pos = 0
        self._write(MAGIC + _record(_OP_HEADER, _s(profile) + _s(library)))
        self._write(self._schema_rec + b"".join(self._ch_recs))
        self._chunk_indexes: list[bytes] = []
        self._counts = [0] * self._nch  # messages written to chunks, per channel
        self._added = [0] * self._nch  # messages added, per channel
        # not yet in a chunk: the (time, channel) sequence, and per channel its rows
        self._p_ch = np.zeros(0, np.int64)
        self._p_t = np.zeros(0, np.int64)
        self._p_rows: list[np.ndarray | None] = [None] * self._nch
        self._last_t: int | None = None
        self._t_min: int | None = None
        self._t_max: int | None = None
        self._closed = False

    def _write(self, b: bytes) -> None:
        self._f.write(b)
        self._pos += len(b)

    def __enter__(self) -> McapWriter:
        return self

    def __exit__(self, *exc) -> None:
        if exc[0] is None:
            self.close()
        else:
            self._f.close()

    def add(self, messages: list[tuple[np.ndarray, np.ndarray]]) -> None:
        """Add a batch: one ``(log_time_ns, data)`` per channel.

        ``log_time_ns`` int64, shape (n_c,), non-decreasing and not earlier than any
        message of a previous batch; ``data`` uint8, shape (n_c, L_c): the serialized
        messages of the channel (all of one size). The publish time is the log time;
        sequence numbers count from 0 per channel.
        """
        if len(messages) != self._nch:
            raise ValueError("one (log_time, data) pair per channel")
        times = [np.asarray(t, dtype=np.int64) for t, _ in messages]
        datas = [np.ascontiguousarray(d, dtype=np.uint8) for _, d in messages]
        for c, (t, d) in enumerate(zip(times, datas, strict=True)):
            if d.ndim != 2 or d.shape[0] != len(t):
                raise ValueError(f"channel {c}: data must be (n, L) with n = len(log_time)")
            prev = self._p_rows[c]
            if prev is not None and len(d) and prev.shape[1] != d.shape[1]:
                raise ValueError(
                    f"channel {c}: messages of {d.shape[1]} bytes, before {prev.shape[1]}"
                )
        ch_of = np.concatenate([np.full(len(t), c, dtype=np.int64) for c, t in enumerate(times)])
        t_all = np.concatenate(times) if times else np.zeros(0, np.int64)
        if len(t_all):
            lo, hi = int(t_all.min()), int(t_all.max())
            if self._last_t is not None and lo < self._last_t:
                raise ValueError("a batch has messages earlier than the previous batch's")
            self._last_t = hi
            self._t_min = lo if self._t_min is None else min(self._t_min, lo)
            self._t_max = hi if self._t_max is None else max(self._t_max, hi)
        order = np.lexsort((ch_of, t_all))
        self._p_ch = np.concatenate([self._p_ch, ch_of[order]])
        self._p_t = np.concatenate([self._p_t, t_all[order]])
        for c, d in enumerate(datas):
            prev = self._p_rows[c]
            if prev is None:
                self._p_rows[c] = d
            elif len(d):
                self._p_rows[c] = np.concatenate([prev, d])
            self._added[c] += len(d)
        while len(self._p_ch) >= self._chunk_messages:
            self._chunk(self._chunk_messages)

    def _chunk(self, k: int) -> None:
        """Write the first ``k`` pending messages as one chunk and its message indexes."""
        nch = self._nch
        chs, ts = self._p_ch[:k], self._p_t[:k]
        self._p_ch, self._p_t = self._p_ch[k:], self._p_t[k:]
        rec_size = np.array(
            [9 + 22 + (r.shape[1] if r is not None else 0) for r in self._p_rows], dtype=np.int64
        )
        sizes = rec_size[chs]
        offs = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        buf = np.zeros(int(sizes.sum()), dtype=np.uint8)
        msg_index: dict[int, bytes] = {}
        for c in range(nch):
            m = chs == c
            if not m.any():
                continue
            n = int(m.sum())
            all_rows = self._p_rows[c]
            assert all_rows is not None
            rows, self._p_rows[c] = all_rows[:n], all_rows[n:]
            ids = self._counts[c] + np.arange(n, dtype=np.int64)
            head = np.zeros(n, dtype=_HEAD)
            head["op"] = _OP_MESSAGE
            head["len"] = 22 + rows.shape[1]
            head["ch"] = c + 1
            head["seq"] = ids & 0xFFFFFFFF
            head["lt"] = ts[m]
            head["pt"] = ts[m]
            full = np.concatenate([head.view(np.uint8).reshape(n, 31), rows], axis=1)
            dst = offs[m][:, None] + np.arange(full.shape[1])
            buf[dst] = full
            ix = np.zeros(n, dtype=[("t", "<u8"), ("o", "<u8")])
            ix["t"], ix["o"] = ts[m], offs[m]
            body = ix.tobytes()
            msg_index[c + 1] = struct.pack("<HI", c + 1, len(body)) + body
            self._counts[c] += n
        raw = buf.tobytes()
        comp = self._compress(raw)
        t0, t1 = int(ts.min()), int(ts.max())
        chunk_body = (
            struct.pack("<QQQI", t0, t1, len(raw), 0)
            + _s("zstd")
            + struct.pack("<Q", len(comp))
            + comp
        )
        chunk_start = self._pos
        self._write(_record(_OP_CHUNK, chunk_body))
        chunk_len = self._pos - chunk_start
        mi_start = self._pos
        mi_offsets = {}
        for cid, body in msg_index.items():
            mi_offsets[cid] = self._pos
            self._write(_record(_OP_MESSAGE_INDEX, body))
        mi_len = self._pos - mi_start
        offs_body = b"".join(struct.pack("<HQ", k_, v) for k_, v in mi_offsets.items())
        self._chunk_indexes.append(
            _record(
                _OP_CHUNK_INDEX,
                struct.pack("<QQQQ", t0, t1, chunk_start, chunk_len)
                + struct.pack("<I", len(offs_body))
                + offs_body
                + struct.pack("<Q", mi_len)
                + _s("zstd")
                + struct.pack("<QQ", len(comp), len(raw)),
            )
        )

    def close(self) -> Path:
        """Write the last chunk, the metadata and the summary; close the file."""
        if self._closed:
            return self.path
        if len(self._p_ch):
            self._chunk(len(self._p_ch))
        nch = self._nch
        meta_index = []
        for name, d in self._metadata:
            start = self._pos
            self._write(_record(_OP_METADATA, _s(name) + _map(d)))
            meta_index.append(
                _record(_OP_METADATA_INDEX, struct.pack("<QQ", start, self._pos - start) + _s(name))
            )
        self._write(_record(_OP_DATA_END, struct.pack("<I", 0)))
        summary_start = self._pos
        groups: list[tuple[int, int, int]] = []

        def group(op: int, recs: list[bytes]) -> None:
            if not recs:
                return
            g0 = self._pos
            for r in recs:
                self._write(r)
            groups.append((op, g0, self._pos - g0))

        group(_OP_SCHEMA, [self._schema_rec])
        group(_OP_CHANNEL, self._ch_recs)
        counts = self._counts
        n_total = int(sum(counts))
        cmc = b"".join(struct.pack("<HQ", c + 1, counts[c]) for c in range(nch))
        stats = _record(
            _OP_STATISTICS,
            struct.pack(
                "<QHIIII",
                n_total,
                1,
                nch,
                0,
                len(self._metadata),
                len(self._chunk_indexes),
            )
            + struct.pack(
                "<QQ",
                int(self._t_min) if n_total and self._t_min is not None else 0,
                int(self._t_max) if n_total and self._t_max is not None else 0,
            )
            + struct.pack("<I", len(cmc))
            + cmc,
        )
        group(_OP_STATISTICS, [stats])
        group(_OP_CHUNK_INDEX, self._chunk_indexes)
        group(_OP_METADATA_INDEX, meta_index)
        summary_offset_start = self._pos
        for op, g0, glen in groups:
            self._write(_record(_OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, g0, glen)))
        self._write(
            _record(_OP_FOOTER, struct.pack("<QQI", summary_start, summary_offset_start, 0))
        )
        self._write(MAGIC)
        self._f.close()
        self._closed = True
        return self.path


def write_mcap(
    path: str | Path,
    *,
    schema: tuple[str, str, bytes],
    channels: list[tuple[str, str, dict[str, str]]],
    messages: list[tuple[np.ndarray, np.ndarray]],
    metadata: list[tuple[str, dict[str, str]]] = (),  # type: ignore[assignment]
    profile: str = "ros2",
    library: str = "traction",
    chunk_messages: int = 20_000,
) -> Path:
    """Write an indexed, zstd-chunked MCAP file in bulk (one schema, fixed-size messages):
    one :class:`McapWriter` batch.

    Parameters
    ----------
    schema, channels, metadata, chunk_messages
        As :class:`McapWriter`.
    messages : list of (log_time_ns, data) per channel
        ``log_time_ns`` int64, shape (n_c,), non-decreasing; ``data`` uint8, shape
        (n_c, L_c): the serialized messages of the channel (all of one size). The
        publish time is the log time; sequence numbers count from 0 per channel.
    """
    w = McapWriter(
        path,
        schema=schema,
        channels=channels,
        metadata=metadata,
        profile=profile,
        library=library,
        chunk_messages=chunk_messages,
    )
    try:
        w.add(messages)
    except BaseException:
        w._f.close()
        raise
    return w.close()
