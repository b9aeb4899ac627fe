"""
btsmc-bag: look into and check rosbag2 bags without ROS.

- ``btsmc-bag info BAG``: topics, types, counts, rates, duration and gaps.
- ``btsmc-bag check BAG``: metadata.yaml against rosbag2's version-9 format and against
  the MCAP files (message counts, time range, schemas and type hashes against the ROS 2
  Jazzy definitions); exit status 1 on any mismatch, 2 when the bag cannot be read.
- ``btsmc-bag check --repair BAG``: rebuild a killed recorder's MCAP summary (every message
  of every written chunk kept; the original is kept as ``*.mcap.broken``) and
  metadata.yaml from what the files hold.
"""

import argparse
from dataclasses import dataclass, field
from pathlib import Path
import re
import sys

from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
import yaml

from .bag import build_metadata, qos_dict, TopicRecord, typestore, write_metadata

QOS_KEYS = {'history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
            'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions'}


def validate_metadata(meta):
    """Return the ways ``meta`` (parsed metadata.yaml) departs from rosbag2's v9 format."""
    p = []
    info = meta.get('rosbag2_bagfile_information') if isinstance(meta, dict) else None
    if not isinstance(info, dict):
        return ['no rosbag2_bagfile_information mapping']

    def need(d, key, kind, where):
        if not isinstance(d, dict) or key not in d:
            p.append(f'{where}: missing {key}')
            return None
        if not isinstance(d[key], kind) or (kind is int and isinstance(d[key], bool)):
            p.append(f'{where}.{key}: {d[key]!r} is not {getattr(kind, "__name__", kind)}')
            return None
        return d[key]

    if info.get('version') != 9:
        p.append(f'version is {info.get("version")!r}, not 9')
    need(info, 'storage_identifier', str, 'bag')
    need(need(info, 'duration', dict, 'bag') or {}, 'nanoseconds', int, 'duration')
    need(need(info, 'starting_time', dict, 'bag') or {}, 'nanoseconds_since_epoch', int,
         'starting_time')
    need(info, 'message_count', int, 'bag')
    for key in ('compression_format', 'compression_mode', 'ros_distro'):
        need(info, key, str, 'bag')
    if 'custom_data' not in info:
        p.append('bag: missing custom_data')
    for i, t in enumerate(need(info, 'topics_with_message_count', list, 'bag') or []):
        where = f'topic[{i}]'
        need(t, 'message_count', int, where)
        tm = need(t, 'topic_metadata', dict, where) or {}
        for key in ('name', 'type', 'serialization_format', 'type_description_hash'):
            need(tm, key, str, where)
        if not str(tm.get('type_description_hash', '')).startswith('RIHS01_'):
            p.append(f'{where}: type_description_hash is not RIHS01_...')
        for j, q in enumerate(need(tm, 'offered_qos_profiles', list, where) or []):
            missing = QOS_KEYS - set(q) if isinstance(q, dict) else QOS_KEYS
            if missing:
                p.append(f'{where}.offered_qos_profiles[{j}]: missing {sorted(missing)}')
    files = need(info, 'files', list, 'bag') or []
    paths = need(info, 'relative_file_paths', list, 'bag') or []
    for i, f in enumerate(files):
        for key, kind in (('path', str), ('message_count', int)):
            need(f, key, kind, f'files[{i}]')
        need(need(f, 'starting_time', dict, f'files[{i}]') or {}, 'nanoseconds_since_epoch',
             int, f'files[{i}].starting_time')
        need(need(f, 'duration', dict, f'files[{i}]') or {}, 'nanoseconds', int,
             f'files[{i}].duration')
    if [f.get('path') for f in files if isinstance(f, dict)] != paths:
        p.append('files[].path and relative_file_paths disagree')
    return p


def schema_hash(msgtype, text):
    """RIHS01 hash of the type a ros2msg schema text describes (concatenated definitions)."""
    types = {}
    for i, part in enumerate(re.split(r'^=+\n', text, flags=re.M)):
        if i == 0:
            name, body = msgtype, part
        else:
            first, _, body = part.partition('\n')
            name = first.split('MSG:', 1)[1].strip()
            if '/msg/' not in name:
                name = name.replace('/', '/msg/', 1)
        types.update(get_types_from_msg(body, name))
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store.hash_rihs01(msgtype)


@dataclass
class McapScan:
    """What one MCAP file holds, read sequentially (tolerant of a truncated end)."""

    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    t_min: dict = field(default_factory=dict)
    t_max: dict = field(default_factory=dict)
    complete: bool = False
    error: str = None
    messages: list = None


def scan_mcap(path, keep_messages=False):
    """Read every record that can be read; note whether the footer (summary) was reached."""
    sc = McapScan(messages=[] if keep_messages else None)
    with open(path, 'rb') as fh:
        try:
            for rec in StreamReader(fh, skip_magic=False).records:
                if isinstance(rec, Schema):
                    sc.schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    sc.channels[rec.id] = rec
                elif isinstance(rec, Message):
                    c = rec.channel_id
                    sc.counts[c] = sc.counts.get(c, 0) + 1
                    sc.t_min[c] = min(sc.t_min.get(c, rec.log_time), rec.log_time)
                    sc.t_max[c] = max(sc.t_max.get(c, rec.log_time), rec.log_time)
                    if keep_messages:
                        sc.messages.append(rec)
                elif isinstance(rec, Footer):
                    sc.complete = True
        except Exception as exc:  # noqa: B902 - a truncated file ends in any parse error
            sc.error = f'{type(exc).__name__}: {exc}'
    return sc


def _load_meta(bag):
    path = Path(bag) / 'metadata.yaml'
    if not path.is_file():
        return None
    return yaml.safe_load(path.read_text())


def check(bag):
    """Return the list of problems found in the bag (empty when it is sound)."""
    bag = Path(bag)
    meta = _load_meta(bag)
    if meta is None:
        return [f'{bag}: no metadata.yaml']
    problems = validate_metadata(meta)
    info = meta.get('rosbag2_bagfile_information', {})
    topics = {t['topic_metadata']['name']: t for t in info.get('topics_with_message_count', [])
              if isinstance(t, dict) and 'topic_metadata' in t}
    counts, t_min, t_max = {}, None, None
    store = typestore()
    for rel in info.get('relative_file_paths', []):
        f = bag / rel
        if not f.is_file():
            problems.append(f'{rel}: listed in metadata but missing')
            continue
        if f.suffix != '.mcap':
            continue
        sc = scan_mcap(f)
        if not sc.complete:
            problems.append(f'{rel}: no summary/footer ({sc.error or "truncated"}): the '
                            'writer did not finish (try --repair)')
        for cid, ch in sc.channels.items():
            schema = sc.schemas.get(ch.schema_id)
            n = sc.counts.get(cid, 0)
            counts[ch.topic] = counts.get(ch.topic, 0) + n
            if n:
                t_min = min(t_min if t_min is not None else sc.t_min[cid], sc.t_min[cid])
                t_max = max(t_max if t_max is not None else sc.t_max[cid], sc.t_max[cid])
            if schema is None:
                problems.append(f'{rel}: channel {ch.topic} has no schema')
                continue
            mtype = schema.name
            if schema.encoding != 'ros2msg' or ch.message_encoding != 'cdr':
                problems.append(f'{rel}: {ch.topic}: encodings {schema.encoding}/'
                                f'{ch.message_encoding}, expected ros2msg/cdr')
            meta_t = topics.get(ch.topic, {}).get('topic_metadata', {})
            if meta_t and meta_t.get('type') != mtype:
                problems.append(f'{ch.topic}: metadata type {meta_t.get("type")} but schema '
                                f'{mtype}')
            if mtype not in store.fielddefs:
                problems.append(f'{ch.topic}: {mtype} is not a ROS 2 Jazzy type known here')
                continue
            jazzy = store.hash_rihs01(mtype)
            try:
                got = schema_hash(mtype, schema.data.decode())
            except Exception as exc:  # noqa: B902 - any parse failure is the finding
                problems.append(f'{ch.topic}: schema does not parse: {exc}')
                got = None
            if got is not None and got != jazzy:
                problems.append(f'{ch.topic}: schema describes {got}, Jazzy {mtype} is {jazzy}')
            for where, h in (('channel metadata', ch.metadata.get('topic_type_hash')),
                             ('metadata.yaml', meta_t.get('type_description_hash'))):
                if h is not None and h != jazzy:
                    problems.append(f'{ch.topic}: {where} type hash {h} != Jazzy {jazzy}')
    for name, t in topics.items():
        if counts.get(name, 0) != t.get('message_count'):
            problems.append(f'{name}: metadata says {t.get("message_count")} messages, the '
                            f'files hold {counts.get(name, 0)}')
    total = sum(counts.values())
    if info.get('message_count') != total:
        problems.append(f'message_count {info.get("message_count")} != {total} in the files')
    if t_min is not None:
        start = info.get('starting_time', {}).get('nanoseconds_since_epoch')
        dur = info.get('duration', {}).get('nanoseconds')
        if start != t_min or dur != t_max - t_min:
            problems.append(f'time range: metadata {start} + {dur} ns, files {t_min} + '
                            f'{t_max - t_min} ns')
    return problems


def repair(bag):
    """Rebuild unfinished MCAP files and metadata.yaml; return a list of what was done."""
    bag = Path(bag)
    done = []

    def natural(p):
        return [int(x) if x.isdigit() else x for x in re.split(r'(\d+)', p.name)]

    files = sorted(bag.glob('*.mcap'), key=natural)
    topics, records = {}, []
    for f in files:
        sc = scan_mcap(f, keep_messages=True)
        if not sc.complete:
            _rewrite(f, sc)
            done.append(f'{f.name}: rebuilt with {len(sc.messages)} messages '
                        f'(original kept as {f.name}.broken)')
        rec = {'path': f.name, 'start': None, 'end': None, 'count': 0}
        for cid, ch in sc.channels.items():
            schema = sc.schemas.get(ch.schema_id)
            if ch.topic not in topics:
                mtype = schema.name if schema else 'unknown'
                qos = yaml.safe_load(ch.metadata.get('offered_qos_profiles', '') or '[]')
                h = ch.metadata.get('topic_type_hash') or (
                    typestore().hash_rihs01(mtype) if mtype in typestore().fielddefs else '')
                msgdef = schema.data.decode() if schema else ''
                topics[ch.topic] = TopicRecord(ch.topic, mtype, qos or [qos_dict()], h, msgdef)
            n = sc.counts.get(cid, 0)
            topics[ch.topic].count += n
            rec['count'] += n
            if n:
                rec['start'] = min(rec['start'] if rec['start'] is not None else sc.t_min[cid],
                                   sc.t_min[cid])
                rec['end'] = max(rec['end'] if rec['end'] is not None else sc.t_max[cid],
                                 sc.t_max[cid])
        records.append(rec)
    write_metadata(bag, build_metadata(list(topics.values()), records))
    done.append(f'metadata.yaml rebuilt: {sum(t.count for t in topics.values())} messages on '
                f'{len(topics)} topics in {len(records)} file(s)')
    return done


def _rewrite(path, sc):
    broken = path.with_name(path.name + '.broken')
    path.rename(broken)
    with open(path, 'wb') as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(profile='ros2', library='btsmc_ros repair')
        sid = {old: w.register_schema(s.name, s.encoding, s.data) for old, s in sc.schemas.items()}
        cid = {old: w.register_channel(c.topic, c.message_encoding, sid.get(c.schema_id, 0),
                                       dict(c.metadata)) for old, c in sc.channels.items()}
        for m in sc.messages:
            w.add_message(cid[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()


def info(bag):
    """Return a human-readable summary of a bag (any storage rosbags reads)."""
    from rosbags.highlevel import AnyReader
    import numpy as np
    lines = []
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as rd:
        times = {c.topic: [] for c in rd.connections}
        types = {c.topic: c.msgtype for c in rd.connections}
        for c, t, _ in rd.messages():
            times[c.topic].append(t)
        dur = (rd.end_time - rd.start_time) * 1e-9 if rd.message_count else 0.0
        lines.append(f'bag:      {bag}')
        lines.append(f'duration: {dur:.3f} s, {rd.message_count} messages, '
                     f'start {rd.start_time * 1e-9:.3f} s')
        lines.append(f'{"topic":<36} {"type":<36} {"count":>7} {"rate Hz":>8} '
                     f'{"max gap s":>9} {"gaps":>5}')
        for topic in sorted(times):
            t = np.sort(np.array(times[topic], dtype=np.int64))
            rate = gap = 0.0
            ngaps = 0
            if t.size > 1:
                d = np.diff(t) * 1e-9
                rate = (t.size - 1) / max((t[-1] - t[0]) * 1e-9, 1e-12)
                gap = float(d.max())
                med = float(np.median(d))
                ngaps = int(np.sum(d > 3.0 * med)) if med > 0 else 0
            lines.append(f'{topic:<36} {types[topic]:<36} {t.size:>7} {rate:>8.2f} '
                         f'{gap:>9.3f} {ngaps:>5}')
    lines.append('gaps: intervals longer than 3 x the median interval of that topic')
    return '\n'.join(lines)


def main(argv=None):
    """Entry point of btsmc-bag."""
    ap = argparse.ArgumentParser(prog='btsmc-bag', description='rosbag2 bag info and checks')
    sub = ap.add_subparsers(dest='cmd', required=True)
    sub.add_parser('info', help='topics, types, counts, rates, gaps').add_argument('bag')
    c = sub.add_parser('check', help='metadata against files and Jazzy definitions')
    c.add_argument('bag')
    c.add_argument('--repair', action='store_true',
                   help='rebuild unfinished MCAP files and metadata.yaml, then check')
    a = ap.parse_args(argv)
    if not Path(a.bag).is_dir():
        sys.stderr.write(f'btsmc-bag: {a.bag} is not a bag folder\n')
        return 2
    if a.cmd == 'info':
        try:
            print(info(a.bag))
        except Exception as exc:  # noqa: B902 - report any reader failure plainly
            sys.stderr.write(f'btsmc-bag: cannot read {a.bag}: {exc}\n')
            return 2
        return 0
    if a.repair:
        for line in repair(a.bag):
            print(f'repaired: {line}')
    problems = check(a.bag)
    for line in problems:
        print(f'MISMATCH: {line}')
    print(f'{a.bag}: {"OK" if not problems else f"{len(problems)} problem(s)"}')
    return 1 if problems else 0


if __name__ == '__main__':
    sys.exit(main())
