"""Read robot logs (CSV files, ROS 2 bags) into :class:`~traction.logs.streams.LogData`.

Both readers return the same thing: per wheel its angle or speed and its motor
input, and the forward accelerometer, each a cleaned stream with its own stamps
(see :mod:`traction.logs.streams`), plus a :class:`ReadReport` that accounts for
every sample.

CSV (:func:`read_csv`)
    One or several files. Every file has a time column [s] (``[log] time_column``);
    each signal is looked up by its column name (ROBOT.toml) in every file and
    stamped by the time column of the file it is in. So BorealTC's ``*_pro_*.csv``
    (wheels, 6.5 Hz) and ``*_imu_*.csv`` (100 Hz), which share one time base, are
    read together: ``read_csv([pro, imu], robot)``. Empty fields, ``nan``/``inf``,
    unparseable text and short rows are rejected per signal, not per row.

ROS 2 bags (:func:`read_bag`)
    A directory with ``metadata.yaml``, or a single ``.mcap`` or ``.db3`` file, read
    with ``rosbags``. ``sensor_msgs/msg/JointState`` (wheels by joint name: position,
    velocity, effort), ``sensor_msgs/msg/Imu``, ``std_msgs/msg/Float64`` for voltage
    or current. Messages are decoded in bulk (:mod:`traction.logs._cdr`); a message
    the bulk decoder cannot parse goes through ``rosbags``' deserializer; one neither
    can parse is rejected as undecodable (counted). Bags without embedded message
    definitions use the ROS 2 Humble type store.

Memory: bags are decoded in batches of :data:`traction.logs._mcap.BATCH` messages
and only the numbers are kept (8 bytes per value: a JointState of two wheels is 5
values, an Imu 7), never the raw messages of the whole bag. MCAP storage (the rosbag2
default) is read by a lean reader (:mod:`traction.logs._mcap`, memory-mapped, one
chunk at a time) that is several times faster than ``rosbags``' message iterator;
SQLite bags, compressed bags and any file the lean reader does not accept go through
``rosbags`` (still in batches). CSV files are parsed whole (pyarrow), only the
columns ROBOT.toml asks for. The decoded streams, the timeline and the estimates are
arrays over the whole log: memory grows with the log's length (about 100 bytes per
timeline step and wheel), which is what bounds the size of a log that can be analysed.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import _cdr, _mcap
from .errors import LogError
from .robot import STANDARD_GRAVITY, RobotConfig, WheelConfig
from .streams import (
    EMPTY_FIELD,
    FIELD_ABSENT,
    SHORT_ROW,
    UNDECODABLE,
    UNPARSEABLE,
    LogData,
    ReadReport,
    Stream,
    StreamReport,
    WheelLog,
    clean,
    unwrap_encoder,
)

__all__ = ["read_bag", "read_csv", "read_log"]

_OK, _EMPTY, _BAD_TEXT, _SHORT = 0, 1, 2, 3
_CODE_REASON = {_EMPTY: EMPTY_FIELD, _BAD_TEXT: UNPARSEABLE, _SHORT: SHORT_ROW}


def _pre(codes: np.ndarray) -> dict[str, np.ndarray]:
    return {reason: codes == c for c, reason in _CODE_REASON.items()}


# --------------------------------------------------------------------------- CSV
class _CsvFile:
    """Header and lazily parsed numeric columns of one CSV file."""

    def __init__(self, path: Path, time_column: str):
        self.path = path
        if not path.is_file():
            raise LogError(f"log file {str(path)!r} does not exist")
        try:
            with path.open(newline="", encoding="utf-8-sig") as f:
                header = next(csv.reader(f), None)
        except (OSError, UnicodeDecodeError) as err:
            raise LogError(f"cannot read {str(path)!r}: {err}") from None
        if not header or not any(h.strip() for h in header):
            raise LogError(f"empty log: {str(path)!r} has no header line")
        self.columns = [h.strip() for h in header]
        self.time_column = time_column
        if time_column not in self.columns:
            raise LogError(
                f"{path.name}: no time column {time_column!r} ([log] time_column); "
                f"columns: {', '.join(self.columns)}"
            )
        self._data: dict[str, tuple[np.ndarray, np.ndarray]] | None = None
        self.wanted: set[str] = {time_column}

    def has(self, col: str) -> bool:
        return col in self.columns

    def get(self, col: str) -> tuple[np.ndarray, np.ndarray]:
        """(values, codes) of a column; codes: 0 ok, 1 empty, 2 unparseable, 3 short row."""
        if self._data is None:
            self._data = self._parse()
        return self._data[col]

    def _parse(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        cols = sorted(self.wanted)
        try:
            import pyarrow as pa
            import pyarrow.csv as pacsv

            table = pacsv.read_csv(
                self.path,
                read_options=pacsv.ReadOptions(encoding="utf-8"),
                parse_options=pacsv.ParseOptions(),
                convert_options=pacsv.ConvertOptions(
                    include_columns=cols,
                    column_types={c: pa.float64() for c in cols},
                    null_values=[""],
                    strings_can_be_null=False,
                ),
            )
        except ImportError:  # pragma: no cover - pyarrow is a dependency
            return self._parse_slow(cols)
        except Exception:  # noqa: BLE001 - text, short rows, odd quoting: lenient parser
            return self._parse_slow(cols)
        if table.num_rows == 0:
            raise LogError(f"empty log: {str(self.path)!r} has a header but no data rows")
        out = {}
        for c in cols:
            arr = table.column(c)
            codes = np.where(arr.is_null().to_numpy(zero_copy_only=False), _EMPTY, _OK)
            vals = arr.to_numpy(zero_copy_only=False).astype(np.float64)
            out[c] = (np.where(codes == _OK, vals, np.nan), codes.astype(np.int8))
        return out

    def _parse_slow(self, cols: list[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Row-by-row parser that records why each field is unusable."""
        idx = {c: self.columns.index(c) for c in cols}
        vals: dict[str, list[float]] = {c: [] for c in cols}
        codes: dict[str, list[int]] = {c: [] for c in cols}
        try:
            with self.path.open(newline="", encoding="utf-8-sig", errors="replace") as f:
                reader = csv.reader(f)
                next(reader, None)
                for row in reader:
                    if not row:
                        continue  # blank line: not a sample (as pyarrow)
                    for c, i in idx.items():
                        if i >= len(row):
                            vals[c].append(math.nan)
                            codes[c].append(_SHORT)
                            continue
                        s = row[i].strip()
                        if not s:
                            vals[c].append(math.nan)
                            codes[c].append(_EMPTY)
                            continue
                        try:
                            vals[c].append(float(s))
                            codes[c].append(_OK)
                        except ValueError:
                            vals[c].append(math.nan)
                            codes[c].append(_BAD_TEXT)
        except (OSError, csv.Error) as err:
            raise LogError(f"cannot parse {str(self.path)!r}: {err}") from None
        if not vals[cols[0]]:
            raise LogError(f"empty log: {str(self.path)!r} has a header but no data rows")
        return {
            c: (np.array(vals[c], dtype=np.float64), np.array(codes[c], dtype=np.int8))
            for c in cols
        }


class _CsvSet:
    """Several CSV files; a column is found in exactly one of them."""

    def __init__(self, paths: Sequence[Path], time_column: str):
        self.files = [_CsvFile(p, time_column) for p in paths]
        self.time_column = time_column

    def find(self, col: str) -> _CsvFile | None:
        hits = [f for f in self.files if f.has(col)]
        if len(hits) > 1:
            raise LogError(
                f"column {col!r} is in several files ({', '.join(f.path.name for f in hits)}); "
                "it must be in exactly one"
            )
        return hits[0] if hits else None

    def listing(self) -> str:
        return "; ".join(f"{f.path.name}: {', '.join(f.columns)}" for f in self.files)

    def require(self, col: str, what: str) -> _CsvFile:
        f = self.find(col)
        if f is None:
            raise LogError(f"missing column {col!r} ({what}); the log has: {self.listing()}")
        f.wanted.add(col)
        return f


def _csv_stream(
    files: _CsvSet,
    f: _CsvFile,
    col: str,
    name: str,
    unit: str,
    scale: float,
    gap: float,
    report: ReadReport,
) -> Stream:
    t, _tcodes = f.get(files.time_column)
    v, codes = f.get(col)
    # a row whose time field is empty or garbage has t = NaN: rejected as a non-finite stamp
    s, rep = clean(
        name, unit, f"{f.path.name}:{col}", t, v * scale, gap_periods=gap, pre_rejected=_pre(codes)
    )
    report.streams[name] = rep
    return s


def _speed_source(w: WheelConfig, available: dict[str, bool], where: str) -> str:
    if w.speed_source != "auto":
        return w.speed_source
    for src in ("velocity", "position", "counts"):
        if available.get(src):
            return src
    raise LogError(
        f"wheel {w.name!r}: no speed signal in the log (looked for velocity, position, "
        f"counts){where}"
    )


def read_csv(paths: str | Path | Sequence[str | Path], robot: RobotConfig) -> LogData:
    """Read a CSV log (one file, or several sharing one time base).

    Parameters
    ----------
    paths : path or sequence of paths
        CSV files. Each has the ``[log] time_column`` [s]; columns as in ROBOT.toml.
    robot : RobotConfig

    Returns
    -------
    LogData
        ``time_origin_ns = 0``: stamps are the CSV's own time [s].

    Raises
    ------
    LogError
        Missing file, empty file, missing column (named, with every file's columns),
        a column in several files, a needed stream with no usable sample.
    """
    plist = [Path(paths)] if isinstance(paths, (str, Path)) else [Path(p) for p in paths]
    if not plist:
        raise LogError("no CSV file given")
    files = _CsvSet(plist, robot.log.time_column)
    gap = robot.log.gap_periods
    report = ReadReport()
    wheels: dict[str, WheelLog] = {}
    plan = []
    for w in robot.wheels:
        avail = {s: files.find(w.column(s)) is not None for s in ("velocity", "position", "counts")}
        src = _speed_source(w, avail, f"; the log has: {files.listing()}")
        col = w.column(src)
        f = files.require(col, f"wheel {w.name!r} {src}, wheels[].{src}_column")
        fi = None
        if robot.motor is not None:
            kind = robot.motor.input
            fi = files.require(
                w.column(kind),
                f"wheel {w.name!r} motor input, wheels[].{kind}_column (motor.input = {kind!r})",
            )
        plan.append((w, src, f, fi))
    imu = robot.imu
    fwd = imu.forward_signal
    ffwd = files.require(
        imu.columns[fwd], f"forward accelerometer, imu.{fwd.replace('.', '_')}_column"
    )
    imu_files = {fwd: ffwd}
    for sig in imu.columns:
        if sig == fwd:
            continue
        fs = files.find(imu.columns[sig])
        if fs is None and sig in imu.columns_explicit:
            files.require(imu.columns[sig], f"imu.{sig.replace('.', '_')}_column")
        if fs is not None:
            fs.wanted.add(imu.columns[sig])
            imu_files[sig] = fs

    for w, src, f, fi in plan:
        col = w.column(src)
        wl = WheelLog(w.name, src)
        if src == "velocity":
            scale = w.sign / robot.wheel_radius if w.velocity_unit == "m/s" else float(w.sign)
            wl.velocity = _csv_stream(
                files, f, col, f"{w.name}.velocity", "rad/s", scale, gap, report
            )
        else:
            raw = _csv_stream(files, f, col, f"{w.name}.angle", src, 1.0, gap, report)
            wl.angle = _to_angle(raw, report.streams[raw.name], w, src, robot)
        if fi is not None and robot.motor is not None:
            kind = robot.motor.input
            wl.input = _csv_stream(
                files,
                fi,
                w.column(kind),
                f"{w.name}.input",
                robot.motor.input_unit,
                float(w.sign),
                gap,
                report,
            )
            wl.input_unit = robot.motor.input_unit
        wheels[w.name] = wl
    imu_streams = {}
    for sig, fs in imu_files.items():
        unit = "m/s^2" if sig.startswith("accel") else "rad/s"
        imu_streams[sig] = _csv_stream(
            files, fs, imu.columns[sig], f"imu.{sig}", unit, 1.0, gap, report
        )
    log = _finish([str(p) for p in plist], 0, wheels, imu_streams, robot, report)
    return log


def _to_angle(
    raw: Stream, rep: StreamReport, w: WheelConfig, src: str, robot: RobotConfig
) -> Stream:
    if src == "counts":
        if robot.counts_per_rev is None:
            raise LogError(
                f"wheel {w.name!r}: the log gives counts but ROBOT.toml has no robot.counts_per_rev"
            )
        scale = w.sign * 2 * math.pi / robot.counts_per_rev
        wrap = w.counts_wrap
    else:
        scale = float(w.sign)
        wrap = w.position_wrap
    return unwrap_encoder(
        raw,
        rep,
        kind=src,
        wrap=wrap,
        scale=scale,
        max_speed=robot.max_wheel_speed,
        gap_periods=robot.log.gap_periods,
    )


def _finish(
    sources: list[str],
    origin_ns: int,
    wheels: dict[str, WheelLog],
    imu_streams: dict[str, Stream],
    robot: RobotConfig,
    report: ReadReport,
) -> LogData:
    """Check every needed stream has data; build accel_forward; sanity notes."""
    for name, rep in report.streams.items():
        if rep.used == 0:
            why = ", ".join(f"{k}: {v}" for k, v in rep.rejected.items()) or "no samples"
            raise LogError(
                f"empty log: stream {name!r} ({rep.source}) has no usable sample "
                f"({rep.read} read; {why})"
            )
    imu = robot.imu
    raw = imu_streams[imu.forward_signal]
    fwd = Stream(
        "imu.accel_forward",
        "m/s^2",
        raw.t,
        imu.forward_sign * raw.values,
        raw.source + (" (x -1)" if imu.forward_sign < 0 else ""),
    )
    if all(f"accel.{a}" in imu_streams for a in "xyz"):
        acc = [imu_streams[f"accel.{a}"] for a in "xyz"]
        if len({len(a) for a in acc}) == 1 and all(np.array_equal(acc[0].t, a.t) for a in acc):
            norm = float(np.median(np.sqrt(sum(a.values**2 for a in acc))))
            g = STANDARD_GRAVITY
            if imu.gravity_included and not 0.7 * g < norm < 1.3 * g:
                report.notes.append(
                    f"accelerometer |a| median {norm:.2f} m/s^2: expected ~{g:.2f} with "
                    "imu.gravity_included = true"
                )
            if not imu.gravity_included and 0.7 * g < norm < 1.3 * g:
                report.notes.append(
                    f"accelerometer |a| median {norm:.2f} m/s^2 looks like gravity is included, "
                    "but imu.gravity_included = false"
                )
            med_fwd = float(np.median(np.abs(raw.values)))
            if med_fwd > 0.5 * g:
                report.notes.append(
                    f"forward axis accel.{imu.forward_axis} has median |a| {med_fwd:.2f} m/s^2: "
                    "it carries gravity; is imu.forward_axis right?"
                )
    return LogData(sources, origin_ns, wheels, fwd, imu_streams, report)


# --------------------------------------------------------------------------- bags
_JOINT_STATE = "sensor_msgs/msg/JointState"
_IMU = "sensor_msgs/msg/Imu"
_FLOAT64 = "std_msgs/msg/Float64"


def _bag_kind(path: Path) -> str:
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise LogError(f"{str(path)!r} is a directory without metadata.yaml: not a ROS 2 bag")
        return "dir"
    if not path.exists():
        raise LogError(f"log {str(path)!r} does not exist")
    if path.suffix not in (".mcap", ".db3"):
        raise LogError(
            f"{str(path)!r}: a bag is a directory with metadata.yaml, a .mcap or a .db3 file"
        )
    if path.stat().st_size == 0:
        raise LogError(f"empty log: {str(path)!r} is an empty file")
    return path.suffix


def read_bag(path: str | Path, robot: RobotConfig) -> LogData:
    """Read a ROS 2 bag.

    Parameters
    ----------
    path : str or Path
        Bag directory (with ``metadata.yaml``), or a ``.mcap`` / ``.db3`` file.
    robot : RobotConfig
        Topics and joint names: ``wheels[].joint_topic``, ``wheels[].joint``,
        ``wheels[].voltage_topic`` / ``current_topic``, ``imu.topic``.

    Returns
    -------
    LogData
        ``time_origin_ns`` is the earliest stamp used; ``t`` counts from it [s].

    Raises
    ------
    LogError
        Not a bag, empty, truncated or corrupt (with how far it got), missing topic
        (named, with the bag's topics and types), wrong message type, missing joint
        (named, with the joint names seen).
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    _bag_kind(p)
    need: dict[str, str] = {}  # topic -> msgtype
    what: dict[str, str] = {}
    for w in robot.wheels:
        need[w.joint_topic] = _JOINT_STATE
        what[w.joint_topic] = "wheels[].joint_topic"
        if robot.motor is not None and robot.motor.input in ("voltage", "current"):
            topic = w.voltage_topic if robot.motor.input == "voltage" else w.current_topic
            need[topic] = _FLOAT64
            kind = robot.motor.input
            what[topic] = f"wheel {w.name!r} {kind}, wheels[].{kind}_topic"
    need[robot.imu.topic] = _IMU
    what[robot.imu.topic] = "imu.topic"
    joints: dict[str, list[str]] = {}
    for w in robot.wheels:
        joints.setdefault(w.joint_topic, []).append(w.joint)

    try:
        reader = AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as err:  # noqa: BLE001 - rosbags/mcap/sqlite raise many types
        raise LogError(
            f"cannot open bag {str(p)!r} (truncated or corrupt?): "
            f"{type(err).__name__}: {err}{_hint(p)}"
        ) from None
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        listing = ", ".join(f"{t} ({m})" for t, m in sorted(topics.items())) or "no topics"
        for topic, msgtype in need.items():
            if topic not in topics:
                raise LogError(f"missing topic {topic!r} ({what[topic]}); the bag has: {listing}")
            if topics[topic] != msgtype:
                raise LogError(f"topic {topic!r} is {topics[topic]}, expected {msgtype}")
        deser = reader.deserialize

        def fresh() -> dict[str, _TopicDecoder]:
            return {t: _TopicDecoder(m, joints.get(t, []), deser) for t, m in need.items()}

        decoders = None
        files = _mcap_files(p, reader)
        if files is not None:
            decoders = fresh()
            try:
                for f in files:
                    for raws, stamps in _mcap.iter_batches(f, set(need)):
                        for topic, r in raws.items():
                            decoders[topic].add(r, stamps[topic])
            except Exception:  # noqa: BLE001 - anything odd: let rosbags read it (and judge)
                decoders = None
        if decoders is None:
            decoders = fresh()
            conns = [c for c in reader.connections if c.topic in need]
            buf: dict[str, list[bytes]] = {t: [] for t in need}
            rcv: dict[str, list[int]] = {t: [] for t in need}
            count = 0
            try:
                for conn, ts, raw in reader.messages(connections=conns):
                    buf[conn.topic].append(bytes(raw))
                    rcv[conn.topic].append(ts)
                    count += 1
                    if count % _mcap.BATCH == 0:
                        for t in need:
                            decoders[t].add(buf[t], rcv[t])
                            buf[t], rcv[t] = [], []
            except Exception as err:  # noqa: BLE001
                raise LogError(
                    f"bag {str(p)!r} is truncated or corrupt: reading stopped after {count} "
                    f"messages: {type(err).__name__}: {err}{_hint(p)}"
                ) from None
            for t in need:
                decoders[t].add(buf[t], rcv[t])
        decoded = {t: d.finish() for t, d in decoders.items()}
        return _decode_bag(p, robot, decoded)
    finally:
        try:
            reader.close()
        except Exception:  # noqa: BLE001,S110 - closing a broken bag must not mask the error
            pass


def _mcap_files(p: Path, reader) -> list[Path] | None:
    """The MCAP files of a bag if the fast reader applies (uncompressed rosbag2 MCAP)."""
    if p.suffix == ".mcap" and p.is_file():
        return [p]
    if not p.is_dir():
        return None
    try:
        (r2,) = reader.readers
        st = getattr(r2, "storage", r2)  # rosbags >= 0.11 wraps the directory reader
        if st.metadata.compression_mode:
            return None
        paths = [Path(s.path) for s in st.storages]
    except (AttributeError, ValueError, TypeError):
        return None
    if not paths or any(q.suffix != ".mcap" for q in paths):
        return None
    return paths


def _hint(p: Path) -> str:
    if p.suffix == ".mcap" or (p.is_dir() and any(p.glob("*.mcap"))):
        return " (an MCAP file cut short by a crash can often be repaired with `mcap recover`)"
    return ""


def _fallback(raws: list[bytes], bad: np.ndarray, msgtype: str, deser) -> dict[int, object]:
    """Deserialize the messages the bulk decoder rejected; {index: msg} for those that work."""
    out = {}
    for i in np.flatnonzero(bad):
        try:
            out[int(i)] = deser(raws[i], msgtype)
        except Exception:  # noqa: BLE001,S112 - counted as undecodable
            continue
    return out


def _stamp_of(msg: object) -> int:
    st = msg.header.stamp  # type: ignore[attr-defined]
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


class _TopicDecoder:
    """Decode one topic's messages batch by batch into numeric arrays.

    Each batch of raw CDR is decoded in bulk (:mod:`traction.logs._cdr`), the messages
    it cannot parse go through ``rosbags`` one by one, and only the numbers are kept:
    the raw bytes of a batch are dropped once it is decoded.
    """

    def __init__(self, msgtype: str, joints: Sequence[str], deser):
        self.msgtype = msgtype
        self.joints = list(joints)
        self.deser = deser
        self.parts: list[dict[str, np.ndarray]] = []
        self.names_seen: set[str] = set()
        self.n = 0

    def add(self, raws: list[bytes], recv_ns: Sequence[int] | np.ndarray) -> None:
        if not len(raws):
            return
        recv = np.asarray(recv_ns, dtype=np.int64)
        deser = self.deser
        if self.msgtype == _IMU:
            stamp, accel, gyro, ok = _cdr.decode_imu(raws)
            for i, m in _fallback(raws, ~ok, _IMU, deser).items():
                stamp[i] = _stamp_of(m)
                la, av = m.linear_acceleration, m.angular_velocity  # type: ignore[attr-defined]
                accel[i] = (la.x, la.y, la.z)
                gyro[i] = (av.x, av.y, av.z)
                ok[i] = True
            part = {"stamp": stamp, "accel": accel, "gyro": gyro, "ok": ok}
        elif self.msgtype == _JOINT_STATE:
            batch = _cdr.decode_joint_states(raws, self.joints)
            for i, m in _fallback(raws, ~batch.ok, _JOINT_STATE, deser).items():
                batch.ok[i] = True
                batch.stamp_ns[i] = _stamp_of(m)
                names = list(m.name)  # type: ignore[attr-defined]
                batch.names_seen.update(names)
                for jn in self.joints:
                    if jn in names:
                        k = names.index(jn)
                        j = batch.joints[jn]
                        j["present"][i] = True
                        for f in ("position", "velocity", "effort"):
                            arr = getattr(m, f)
                            if len(arr) == len(names):
                                j[f][i] = arr[k]
                                j[f"has_{f}"][i] = True
            self.names_seen.update(batch.names_seen)
            part = {"stamp": batch.stamp_ns, "ok": batch.ok}
            for jn in self.joints:
                for k, arr in batch.joints[jn].items():
                    part[f"{jn}\0{k}"] = arr
        else:
            data, ok = _cdr.decode_float64(raws)
            for i, m in _fallback(raws, ~ok, _FLOAT64, deser).items():
                data[i] = m.data  # type: ignore[attr-defined]
                ok[i] = True
            part = {"data": data, "ok": ok}
        part["recv"] = recv
        self.parts.append(part)
        self.n += len(raws)

    def finish(self) -> dict[str, Any]:
        """The concatenated arrays (``n``, ``names_seen`` and the decoded fields)."""
        out: dict[str, Any] = {"n": self.n, "names_seen": self.names_seen}
        if self.parts:
            for k in self.parts[0]:
                out[k] = np.concatenate([q[k] for q in self.parts])
        self.parts = []
        return out


def _decode_bag(p, robot, dec) -> LogData:
    report = ReadReport()
    gap = robot.log.gap_periods
    for topic, d in dec.items():
        if not d["n"]:
            raise LogError(f"empty log: topic {topic!r} has no messages in {str(p)!r}")

    def choose_stamps(topic: str, header_ns: np.ndarray, ok: np.ndarray) -> np.ndarray:
        rc = dec[topic]["recv"]
        if robot.log.stamp == "receive":
            return rc
        if ok.any() and not header_ns[ok].any():
            report.notes.append(f"{topic}: header stamps are all zero; using the bag receive time")
            return rc
        return header_ns

    # ---- IMU
    topic = robot.imu.topic
    d = dec[topic]
    stamp, accel, gyro, ok = d["stamp"], d["accel"], d["gyro"], d["ok"]
    pending: list[tuple[str, str, str, np.ndarray, np.ndarray, dict]] = []
    st = choose_stamps(topic, stamp, ok)
    for k, a in enumerate("xyz"):
        pending.append(
            (
                f"imu.accel.{a}",
                "m/s^2",
                f"{topic}.linear_acceleration.{a}",
                st,
                accel[:, k],
                {UNDECODABLE: ~ok},
            )
        )
        pending.append(
            (
                f"imu.gyro.{a}",
                "rad/s",
                f"{topic}.angular_velocity.{a}",
                st,
                gyro[:, k],
                {UNDECODABLE: ~ok},
            )
        )

    # ---- joints
    by_topic: dict[str, list[WheelConfig]] = {}
    for w in robot.wheels:
        by_topic.setdefault(w.joint_topic, []).append(w)
    wheel_plan: dict[str, tuple[WheelConfig, str]] = {}
    for topic, ws in by_topic.items():
        d = dec[topic]
        names_seen = d["names_seen"]
        st = choose_stamps(topic, d["stamp"], d["ok"])
        batch_ok = d["ok"]
        for w in ws:
            j = {k.split("\0", 1)[1]: v for k, v in d.items() if k.startswith(w.joint + "\0")}
            if not j["present"].any():
                seen = ", ".join(sorted(names_seen)) or "none"
                raise LogError(
                    f"missing joint {w.joint!r} (wheel {w.name!r}, wheels[].joint) on "
                    f"{topic!r}; joint names in the bag: {seen}"
                )
            pres = j["present"] | ~batch_ok  # undecodable messages may have carried it: count
            if w.speed_source == "counts":
                raise LogError(
                    f"wheel {w.name!r}: speed_source = 'counts' is not available in a "
                    "bag (JointState gives position, velocity)"
                )
            src = _speed_source(
                w,
                {"velocity": j["has_velocity"].any(), "position": j["has_position"].any()},
                f" on {topic!r} joint {w.joint!r}",
            )
            wheel_plan[w.name] = (w, src)
            fields = [src]
            if robot.motor is not None and robot.motor.input == "effort":
                fields.append("effort")
            for f in fields:
                pre = {UNDECODABLE: ~batch_ok[pres], FIELD_ABSENT: ~j[f"has_{f}"][pres]}
                suffix = {"position": "angle", "effort": "input"}.get(f, f)
                sname = f"{w.name}.{suffix}"
                pending.append((sname, f, f"{topic}[{w.joint}].{f}", st[pres], j[f][pres], pre))

    # ---- Float64 inputs
    if robot.motor is not None and robot.motor.input in ("voltage", "current"):
        for w in robot.wheels:
            topic = w.voltage_topic if robot.motor.input == "voltage" else w.current_topic
            data, ok = dec[topic]["data"], dec[topic]["ok"]
            pending.append(
                (
                    f"{w.name}.input",
                    robot.motor.input,
                    topic,
                    dec[topic]["recv"],
                    data,
                    {UNDECODABLE: ~ok},
                )
            )

    # ---- common time origin, cleaning
    valid = [s[3][~s[5][UNDECODABLE]] for s in pending if (~s[5][UNDECODABLE]).any()]
    if not valid:
        raise LogError(f"corrupt bag {str(p)!r}: no message could be decoded")
    origin = int(min(int(v.min()) for v in valid))
    streams: dict[str, Stream] = {}
    for name, unit, source, st_ns, vals, pre in pending:
        t = (st_ns - origin).astype(np.float64) * 1e-9
        scale, out_unit = 1.0, unit
        wname = name.split(".")[0]
        if wname in wheel_plan:
            w, _src = wheel_plan[wname]
            if name.endswith(".velocity"):
                scale = w.sign / robot.wheel_radius if w.velocity_unit == "m/s" else float(w.sign)
                out_unit = "rad/s"
            elif name.endswith(".input"):
                scale = float(w.sign)
                out_unit = robot.motor.input_unit if robot.motor else unit
            elif name.endswith(".angle"):
                out_unit = "position"
        s, rep = clean(name, out_unit, source, t, vals * scale, gap_periods=gap, pre_rejected=pre)
        report.streams[name] = rep
        streams[name] = s

    wheels: dict[str, WheelLog] = {}
    for w in robot.wheels:
        _, src = wheel_plan[w.name]
        wl = WheelLog(w.name, src)
        if src == "velocity":
            wl.velocity = streams[f"{w.name}.velocity"]
        else:
            key = f"{w.name}.angle"
            wl.angle = _to_angle(streams[key], report.streams[key], w, "position", robot)
        if robot.motor is not None:
            wl.input = streams[f"{w.name}.input"]
            wl.input_unit = robot.motor.input_unit
        wheels[w.name] = wl
    imu_streams = {k[4:]: v for k, v in streams.items() if k.startswith("imu.")}
    return _finish([str(p)], origin, wheels, imu_streams, robot, report)


def read_log(paths: str | Path | Sequence[str | Path], robot: RobotConfig) -> LogData:
    """Read a log of either kind: ``.csv`` file(s) -> :func:`read_csv`, else :func:`read_bag`."""
    plist = [Path(paths)] if isinstance(paths, (str, Path)) else [Path(p) for p in paths]
    if plist and all(p.suffix.lower() == ".csv" for p in plist):
        return read_csv(plist, robot)
    if len(plist) != 1:
        raise LogError("give one bag (directory, .mcap or .db3) or one or more .csv files")
    return read_bag(plist[0], robot)
