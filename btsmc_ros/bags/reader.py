"""
One reader for every rosbag2 bag: MCAP through the mcap library, sqlite3 through sqlite3.

Reads what ``ros2 bag record`` writes in Humble to Jazzy and later (metadata.yaml versions
4 to 9), split files, and a bare ``.mcap`` or ``.db3`` file given without metadata.yaml
(as ``ros2 bag info FILE`` accepts). Messages come back as the serialized bytes stored,
so a topic whose type this machine does not know is listed and replayed all the same;
its schema text is kept where the bag stores one. Service-event topics
(``*/srv/*_Event`` types, recorded by Jazzy's ``ros2 bag record --all``) are marked.

Every failure to read is a :class:`BagError` whose text names the file and the problem
and, where there is one, the fix.

Used by ``btsmc-bag``, ``btsmc-report`` and ``replay``.
"""

from dataclasses import dataclass, field
import heapq
from pathlib import Path
import re
import sqlite3

import yaml

REPAIR_HINT = 'try: btsmc-bag check --repair {bag}'

# rmw enum values used by metadata versions before 9 (QoS stored as YAML with integers).
_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                4: 'best_available'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
               4: 'best_available'}
_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_LIVELINESS = {0: 'system_default', 1: 'automatic', 2: 'manual_by_node', 3: 'manual_by_topic',
               4: 'unknown', 5: 'best_available'}


class BagError(Exception):
    """A bag that cannot be read: the message names the file, the problem and any fix."""


@dataclass
class Topic:
    """One topic of a bag."""

    name: str
    msgtype: str
    serialization_format: str = 'cdr'
    offered_qos: list = field(default_factory=list)  # dicts in v9 form (strings)
    type_hash: str = ''
    schema: str = ''            # message definition text, '' where the bag stores none
    schema_encoding: str = ''   # 'ros2msg', 'ros2idl', ...
    count: int = 0              # messages in the files

    @property
    def service_event(self):
        """Return whether this topic carries service events (Jazzy service recording)."""
        return bool(re.fullmatch(r'[^/]+/srv/\w+_Event', self.msgtype))


@dataclass
class Bag:
    """A bag opened for reading: its files, topics and (parsed) metadata.yaml."""

    path: Path
    storage: str                # 'mcap' or 'sqlite3'
    files: list
    topics: dict
    metadata: dict = None       # rosbag2_bagfile_information, None for a bare file
    version: int = None
    start_ns: int = None
    end_ns: int = None

    @property
    def message_count(self):
        """Return the number of messages in the files."""
        return sum(t.count for t in self.topics.values())

    def messages(self, topics=None):
        """
        Yield (log time ns, topic name, serialized bytes) over the files in time order.

        Parameters
        ----------
        topics : iterable of str, optional
            Topic names to read; None reads all.

        """
        want = None if topics is None else set(topics)
        if want is not None and not want:
            return
        if self.storage == 'mcap':
            streams = [_mcap_messages(self, f, want) for f in self.files]
        else:
            streams = [_sqlite_messages(self, f, want) for f in self.files]
        yield from heapq.merge(*streams, key=lambda m: m[0])


def normalise_qos(value):
    """
    Return offered QoS profiles as a list of v9-style dicts.

    Versions before 9 store them as a YAML string with rmw's integer enums; version 9
    stores a list with names. Anything unreadable gives an empty list (no QoS known).
    """
    if isinstance(value, str):
        try:
            value = yaml.safe_load(value) if value.strip() else []
        except yaml.YAMLError:
            return []
    if not isinstance(value, list):
        return []
    out = []
    for q in value:
        if not isinstance(q, dict):
            continue
        q = dict(q)
        for key, names in (('reliability', _RELIABILITY), ('durability', _DURABILITY),
                           ('history', _HISTORY), ('liveliness', _LIVELINESS)):
            if isinstance(q.get(key), int) and not isinstance(q.get(key), bool):
                q[key] = names.get(q[key], 'unknown')
        out.append(q)
    return out


def open_bag(path):
    """
    Open a bag folder, or a bare .mcap/.db3 file, for reading.

    Parameters
    ----------
    path : str or Path
        The bag folder (with metadata.yaml, or holding .mcap/.db3 files) or one file.

    Returns
    -------
    Bag

    Raises
    ------
    BagError
        Whatever keeps the bag from being read, in one line naming the file.

    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or folder')
    meta = None
    if path.is_file():
        if path.name == 'metadata.yaml':
            return open_bag(path.parent)
        files = [path]
    else:
        meta = _read_metadata(path)
        if meta is not None:
            listed = meta.get('relative_file_paths') or [
                f.get('path') for f in meta.get('files') or [] if isinstance(f, dict)]
            files = [path / str(rel) for rel in listed]
            missing = [f.name for f in files if not f.is_file()]
            if missing:
                raise BagError(f'{path}: metadata.yaml lists {missing}, not in the folder')
        else:
            files = sorted(list(path.glob('*.mcap')) + list(path.glob('*.db3')),
                           key=_natural)
            if not files:
                raise BagError(f'{path}: not a bag: no metadata.yaml and no .mcap or .db3 '
                               'file in it')
    kinds = {storage_of(f) for f in files}
    if len(kinds) != 1:
        raise BagError(f'{path}: files of more than one storage ({sorted(kinds)})')
    storage = kinds.pop()
    bag = Bag(path=path, storage=storage, files=files, topics={}, metadata=meta,
              version=(meta or {}).get('version'))
    if meta is not None:
        for t in meta.get('topics_with_message_count') or []:
            tm = t.get('topic_metadata') if isinstance(t, dict) else None
            if not isinstance(tm, dict) or 'name' not in tm:
                continue
            bag.topics[tm['name']] = Topic(
                tm['name'], str(tm.get('type', '')), str(tm.get('serialization_format', 'cdr')),
                normalise_qos(tm.get('offered_qos_profiles')),
                str(tm.get('type_description_hash') or ''))
    for f in files:
        if storage == 'mcap':
            _mcap_summary(bag, f)
        else:
            _sqlite_summary(bag, f)
    return bag


def _natural(p):
    return [int(x) if x.isdigit() else x for x in re.split(r'(\d+)', p.name)]


def storage_of(f):
    """Return 'mcap' or 'sqlite3' from a file's first bytes; BagError for anything else."""
    with open(f, 'rb') as fh:
        head = fh.read(16)
    if head.startswith(b'\x89MCAP'):
        return 'mcap'
    if head.startswith(b'SQLite format 3\x00'):
        return 'sqlite3'
    raise BagError(f'{f}: neither MCAP nor SQLite (first bytes {head[:8]!r}); not a bag file')


def _read_metadata(folder):
    p = folder / 'metadata.yaml'
    if not p.is_file():
        return None
    try:
        doc = yaml.safe_load(p.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise BagError(f'{p}: not YAML ({type(exc).__name__}); a recorder killed before '
                       f'closing leaves this: {REPAIR_HINT.format(bag=folder)}') from None
    info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f'{p}: no rosbag2_bagfile_information mapping; not rosbag2 metadata')
    return info


def _span(bag, t):
    bag.start_ns = t if bag.start_ns is None else min(bag.start_ns, t)
    bag.end_ns = t if bag.end_ns is None else max(bag.end_ns, t)


# --- MCAP -----------------------------------------------------------------------------

def _mcap_reader(bag, f, fh):
    from mcap.reader import make_reader
    try:
        reader = make_reader(fh)
        summary = reader.get_summary()
    except Exception as exc:  # noqa: B902 - the mcap library raises many kinds
        raise BagError(f'{f}: damaged MCAP file ({type(exc).__name__}: {exc}); '
                       + REPAIR_HINT.format(bag=bag.path)) from None
    if summary is None:
        raise BagError(f'{f}: MCAP file without a summary (the writer did not finish); '
                       + REPAIR_HINT.format(bag=bag.path))
    return reader, summary


def _mcap_summary(bag, f):
    with open(f, 'rb') as fh:
        _, summary = _mcap_reader(bag, f, fh)
    stats = summary.statistics
    counts = dict(stats.channel_message_counts) if stats else {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        t = bag.topics.get(ch.topic)
        if t is None:
            t = bag.topics[ch.topic] = Topic(
                ch.topic, schema.name if schema else '', ch.message_encoding,
                normalise_qos(ch.metadata.get('offered_qos_profiles', '')),
                ch.metadata.get('topic_type_hash', ''))
        if schema is not None and not t.schema:
            t.schema = schema.data.decode(errors='replace')
            t.schema_encoding = schema.encoding
            t.msgtype = t.msgtype or schema.name
        t.count += counts.get(cid, 0)
    if stats and stats.message_count:
        _span(bag, stats.message_start_time)
        _span(bag, stats.message_end_time)


def _mcap_messages(bag, f, want):
    with open(f, 'rb') as fh:
        reader, _ = _mcap_reader(bag, f, fh)
        try:
            for _, channel, msg in reader.iter_messages(
                    topics=None if want is None else sorted(want), log_time_order=True):
                yield msg.log_time, channel.topic, bytes(msg.data)
        except Exception as exc:  # noqa: B902 - a chunk that fails its CRC or decompression
            raise BagError(f'{f}: damaged MCAP data ({type(exc).__name__}: {exc}); '
                           + REPAIR_HINT.format(bag=bag.path)) from None


# --- sqlite3 --------------------------------------------------------------------------

def _connect(bag, f):
    try:
        con = sqlite3.connect(f'file:{f}?mode=ro', uri=True)
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    except sqlite3.DatabaseError as exc:
        raise BagError(f'{f}: damaged sqlite3 file ({exc})') from None
    if not {'topics', 'messages'} <= tables:
        con.close()
        raise BagError(f'{f}: sqlite3 file without rosbag2 topics/messages tables')
    return con, tables


def _sqlite_summary(bag, f):
    con, tables = _connect(bag, f)
    try:
        cols = {r[1] for r in con.execute('PRAGMA table_info(topics)')}
        qos = 'offered_qos_profiles' if 'offered_qos_profiles' in cols else "''"
        thash = 'type_description_hash' if 'type_description_hash' in cols else "''"
        defs = {}
        if 'message_definitions' in tables:
            for typ, enc, text in con.execute(
                    'SELECT topic_type, encoding, encoded_message_definition '
                    'FROM message_definitions'):
                defs[typ] = (enc, text)
        rows = con.execute(f'SELECT t.name, t.type, t.serialization_format, {qos}, {thash}, '
                           'COUNT(m.id), MIN(m.timestamp), MAX(m.timestamp) FROM topics t '
                           'LEFT JOIN messages m ON m.topic_id = t.id GROUP BY t.id').fetchall()
    except sqlite3.DatabaseError as exc:
        raise BagError(f'{f}: damaged sqlite3 file ({exc})') from None
    finally:
        con.close()
    for name, typ, fmt, q, h, n, t0, t1 in rows:
        t = bag.topics.get(name)
        if t is None:
            t = bag.topics[name] = Topic(name, typ, fmt, normalise_qos(q), h or '')
        if typ in defs and not t.schema:
            t.schema_encoding, t.schema = defs[typ]
        t.count += n
        if n:
            _span(bag, t0)
            _span(bag, t1)


def _sqlite_messages(bag, f, want):
    con, _ = _connect(bag, f)
    try:
        q = ('SELECT m.timestamp, t.name, m.data FROM messages m JOIN topics t '
             'ON m.topic_id = t.id')
        args = ()
        if want is not None:
            q += f' WHERE t.name IN ({",".join("?" * len(want))})'
            args = tuple(want)
        for ts, name, data in con.execute(q + ' ORDER BY m.timestamp, m.id', args):
            yield ts, name, bytes(data)
    except sqlite3.DatabaseError as exc:
        raise BagError(f'{f}: damaged sqlite3 file ({exc})') from None
    finally:
        con.close()
