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

__all__ = ["McapFormatError", "iter_batches"]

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
        self.batch = {k: [] for k in self.batch}
        self.stamps = {k: [] for k in self.stamps}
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
        elif op == _OP_CHANNEL:
            state.channel(buf, body, nxt)
        elif op == _OP_CHUNK and not in_chunk:
            yield body, nxt
        elif op in (_OP_DATA_END, _OP_FOOTER) and not in_chunk:
            return
        off = nxt
    if not in_chunk:
        raise McapFormatError("no data-end or footer record: the file is truncated")


def iter_batches(
    path: str | Path, topics: set[str]
) -> Iterator[tuple[dict[str, list[bytes]], dict[str, np.ndarray]]]:
    """Yield ``(raws, log_times_ns)`` per topic in batches of about :data:`BATCH` messages.

    Raises
    ------
    McapFormatError
        Not an MCAP file, truncated, or a feature this reader does not handle. Raised
        before anything is yielded only for a bad magic; a truncation is found when it
        is reached (the caller then discards what it got and falls back).
    """
    p = Path(path)
    with p.open("rb") as f:
        if p.stat().st_size < len(MAGIC) or f.read(len(MAGIC)) != MAGIC:
            raise McapFormatError("not an MCAP file (bad magic)")
        # mapped, not read: memory is one chunk at a time, not the file
        mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    buf = memoryview(mm)
    try:
        state = _State(set(topics))
        walk = _records(buf, 8, len(buf), state, in_chunk=False)
        for cbody, cend in walk:
            if state.count >= BATCH:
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
            cbuf = memoryview(raw)
            for _ in _records(cbuf, 0, len(cbuf), state, in_chunk=True):
                pass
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
    """Write an indexed, zstd-chunked MCAP file in bulk (one schema, fixed-size messages).

    Parameters
    ----------
    schema : (name, encoding, data)
        The one schema (id 1), e.g. ``("traction_msgs/msg/WheelSlip", "ros2msg", defn)``.
    channels : list of (topic, message_encoding, metadata)
        Channel ids 1, 2, ... in this order, all with the schema.
    messages : list of (log_time_ns, data) per channel
        ``log_time_ns`` int64, shape (n_c,), non-decreasing; ``data`` uint8, shape
        (n_c, L_c): the serialized messages of the channel (all of one size). The
        publish time is the log time; sequence numbers count from 0 per channel.
    metadata : list of (name, dict)
    chunk_messages : int
        Messages per chunk.

    The file has the summary section (schema, channels, statistics, chunk indexes,
    metadata index) and a message index per chunk, so readers seek by time.
    """
    try:
        from compression import zstd  # type: ignore[import-not-found]

        compress = zstd.compress
    except ImportError:
        try:
            from backports import zstd  # type: ignore[no-redef]

            compress = zstd.compress
        except ImportError:  # pragma: no cover
            import zstandard

            compress = zstandard.ZstdCompressor().compress
    nch = len(channels)
    if len(messages) != nch:
        raise ValueError("one (log_time, data) pair per channel")
    # one global order by (time, channel)
    times = [np.asarray(t, dtype=np.int64) for t, _ in messages]
    datas = [np.ascontiguousarray(d, dtype=np.uint8) for _, d in messages]
    for c, (t, d) in enumerate(zip(times, datas, strict=True)):
        if d.ndim != 2 or d.shape[0] != len(t):
            raise ValueError(f"channel {c}: data must be (n, L) with n = len(log_time)")
    ch_of = np.concatenate([np.full(len(t), c, dtype=np.int64) for c, t in enumerate(times)])
    idx_of = np.concatenate([np.arange(len(t), dtype=np.int64) for t in times])
    t_all = np.concatenate(times) if times else np.zeros(0, np.int64)
    order = np.lexsort((ch_of, t_all))
    rec_size = np.array([9 + 22 + d.shape[1] for d in datas], dtype=np.int64)

    out = bytearray(MAGIC)
    out += _record(_OP_HEADER, _s(profile) + _s(library))
    sname, senc, sdata = schema
    schema_rec = _record(
        _OP_SCHEMA, struct.pack("<H", 1) + _s(sname) + _s(senc) + struct.pack("<I", len(sdata))
    )
    schema_rec += bytes(sdata)
    ch_recs = [
        _record(_OP_CHANNEL, struct.pack("<HH", c + 1, 1) + _s(topic) + _s(enc) + _map(meta))
        for c, (topic, enc, meta) in enumerate(channels)
    ]
    out += schema_rec
    for r in ch_recs:
        out += r
    chunk_indexes: list[bytes] = []
    counts = [0] * nch
    for s0 in range(0, len(order), chunk_messages):
        sel = order[s0 : s0 + chunk_messages]
        chs, ids, ts = ch_of[sel], idx_of[sel], t_all[sel]
        sizes = rec_size[chs]
        offs = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        buf = np.zeros(int(sizes.sum()), dtype=np.uint8)
        msg_index: dict[int, bytes] = {}
        for c in range(nch):
            m = chs == c
            if not m.any():
                continue
            rows = datas[c][ids[m]]
            n = len(rows)
            head = np.zeros(
                n,
                dtype=np.dtype(
                    [
                        ("op", "u1"),
                        ("len", "<u8"),
                        ("ch", "<u2"),
                        ("seq", "<u4"),
                        ("lt", "<u8"),
                        ("pt", "<u8"),
                    ]
                ),
            )
            head["op"] = _OP_MESSAGE
            head["len"] = 22 + datas[c].shape[1]
            head["ch"] = c + 1
            head["seq"] = ids[m] & 0xFFFFFFFF
            head["lt"] = ts[m]
            head["pt"] = ts[m]
            full = np.concatenate([head.view(np.uint8).reshape(n, 31), rows], axis=1)
            dst = offs[m][:, None] + np.arange(full.shape[1])
            buf[dst] = full
            ix = np.zeros(n, dtype=[("t", "<u8"), ("o", "<u8")])
            ix["t"], ix["o"] = ts[m], offs[m]
            body = ix.tobytes()
            msg_index[c + 1] = struct.pack("<HI", c + 1, len(body)) + body
            counts[c] += n
        raw = buf.tobytes()
        comp = compress(raw)
        t0, t1 = int(ts.min()), int(ts.max())
        chunk_body = (
            struct.pack("<QQQI", t0, t1, len(raw), 0)
            + _s("zstd")
            + struct.pack("<Q", len(comp))
            + comp
        )
        chunk_start = len(out)
        out += _record(_OP_CHUNK, chunk_body)
        chunk_len = len(out) - chunk_start
        mi_start = len(out)
        mi_offsets = {}
        for cid, body in msg_index.items():
            mi_offsets[cid] = len(out)
            out += _record(_OP_MESSAGE_INDEX, body)
        mi_len = len(out) - mi_start
        offs_body = b"".join(struct.pack("<HQ", k, v) for k, v in mi_offsets.items())
        chunk_indexes.append(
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
    meta_index = []
    for name, d in metadata:
        start = len(out)
        out += _record(_OP_METADATA, _s(name) + _map(d))
        meta_index.append(
            _record(_OP_METADATA_INDEX, struct.pack("<QQ", start, len(out) - start) + _s(name))
        )
    out += _record(_OP_DATA_END, struct.pack("<I", 0))
    summary_start = len(out)
    groups: list[tuple[int, int, int]] = []

    def group(op: int, recs: list[bytes]) -> None:
        nonlocal out
        if not recs:
            return
        g0 = len(out)
        for r in recs:
            out += r
        groups.append((op, g0, len(out) - g0))

    group(_OP_SCHEMA, [schema_rec])
    group(_OP_CHANNEL, ch_recs)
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
            len(metadata),
            len(chunk_indexes),
        )
        + struct.pack(
            "<QQ",
            int(t_all.min()) if n_total else 0,
            int(t_all.max()) if n_total else 0,
        )
        + struct.pack("<I", len(cmc))
        + cmc,
    )
    group(_OP_STATISTICS, [stats])
    group(_OP_CHUNK_INDEX, chunk_indexes)
    group(_OP_METADATA_INDEX, meta_index)
    summary_offset_start = len(out)
    for op, g0, glen in groups:
        out += _record(_OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, g0, glen))
    out += _record(_OP_FOOTER, struct.pack("<QQI", summary_start, summary_offset_start, 0))
    out += MAGIC
    p = Path(path)
    p.write_bytes(bytes(out))
    return p
