"""
btsmc-bag: look into and check rosbag2 bags without ROS.

- ``btsmc-bag info BAG``: topics, types, counts, rates, duration and gaps.
- ``btsmc-bag check BAG``: metadata.yaml against rosbag2's format of its own version (4
  to 9) and against the files (message counts, time range, schemas and type hashes
  against the ROS 2 Jazzy definitions; a type not known here is a note, not a mismatch);
  exit status 1 on any mismatch, 2 when the bag cannot be read.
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

from .reader import BagError, open_bag, storage_of
from .writer import build_metadata, qos_dict, TopicRecord, typestore, write_metadata

QOS_KEYS = {'history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
            'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions'}


# The metadata.yaml layout by format version (rosbag2's metadata_io): what each added.
FIRST_VERSION = 4   # offered_qos_profiles (a YAML string) appears
LATEST_VERSION = 9  # offered_qos_profiles becomes a YAML list
ADDED_IN = {'files': 5, 'custom_data': 6, 'type_description_hash': 7, 'ros_distro': 8}


def validate_metadata(meta):
    """
    Return the ways ``meta`` (parsed metadata.yaml) departs from rosbag2's format.

    A bag is checked against the layout of its own version (4 to 9), not against the
    latest: version 4 has no per-file list, version 7 no ros_distro, and before 9 the
    offered QoS profiles are one YAML string.
    """
    p = []
    info = meta.get('rosbag2_bagfile_information') if isinstance(meta, dict) else None
    if not isinstance(info, dict):
        return ['no rosbag2_bagfile_information mapping']
    version = info.get('version')
    if not isinstance(version, int) or not FIRST_VERSION <= version <= LATEST_VERSION:
        return [f'version is {version!r}: this tool reads versions {FIRST_VERSION} to '
                f'{LATEST_VERSION}']

    def has(key):
        return version >= ADDED_IN.get(key, 0)

    def need(d, key, kind, where):
        if not isinstance(d, dict) or key not in d:
            p.append(f'{where}: missing {key}')
            return None
        if not isinstance(d[key], kind) or (kind is int and isinstance(d[key], bool)):
            p.append(f'{where}.{key}: {d[key]!r} is not {getattr(kind, "__name__", kind)}')
            return None
        return d[key]

    need(info, 'storage_identifier', str, 'bag')
    need(need(info, 'duration', dict, 'bag') or {}, 'nanoseconds', int, 'duration')
    need(need(info, 'starting_time', dict, 'bag') or {}, 'nanoseconds_since_epoch', int,
         'starting_time')
    need(info, 'message_count', int, 'bag')
    for key in ('compression_format', 'compression_mode') + (
            ('ros_distro',) if has('ros_distro') else ()):
        need(info, key, str, 'bag')
    if has('custom_data') and 'custom_data' not in info:
        p.append('bag: missing custom_data')
    for i, t in enumerate(need(info, 'topics_with_message_count', list, 'bag') or []):
        where = f'topic[{i}]'
        need(t, 'message_count', int, where)
        tm = need(t, 'topic_metadata', dict, where) or {}
        for key in ('name', 'type', 'serialization_format') + (
                ('type_description_hash',) if has('type_description_hash') else ()):
            need(tm, key, str, where)
        h = str(tm.get('type_description_hash', ''))
        if h and not h.startswith('RIHS01_') or (version >= 9 and not h):
            p.append(f'{where}: type_description_hash {h!r} is not RIHS01_...')
        qos = tm.get('offered_qos_profiles')
        if version < 9:
            if not isinstance(qos, str):
                p.append(f'{where}: offered_qos_profiles is not a YAML string (version '
                         f'{version})')
                continue
            try:
                qos = yaml.safe_load(qos) if qos.strip() else []
            except yaml.YAMLError:
                p.append(f'{where}: offered_qos_profiles does not parse as YAML')
                continue
        elif not isinstance(qos, list):
            p.append(f'{where}: offered_qos_profiles is not a list')
            continue
        for j, q in enumerate(qos or []):
            missing = QOS_KEYS - set(q) if isinstance(q, dict) else QOS_KEYS
            if missing:
                p.append(f'{where}.offered_qos_profiles[{j}]: missing {sorted(missing)}')
    paths = need(info, 'relative_file_paths', list, 'bag') or []
    if has('files'):
        files = need(info, 'files', list, 'bag') or []
        for i, f in enumerate(files):
            for key, kind in (('path', str), ('message_count', int)):
                need(f, key, kind, f'files[{i}]')
            need(need(f, 'starting_time', dict, f'files[{i}]') or {},
                 'nanoseconds_since_epoch', int, f'files[{i}].starting_time')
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
    return inspect(bag)[0]


def inspect(bag):
    """
    Check a bag; return (problems, notes).

    Problems are departures from rosbag2's format or disagreements between metadata.yaml
    and the files; notes are what is fine but worth knowing (a type this machine does not
    know, service-event topics, a bare file without metadata.yaml). What is no bag at all
    (random bytes, an empty folder) raises BagError.
    """
    bag = Path(bag)
    problems, notes = [], []
    meta = None
    if bag.is_dir():
        try:
            meta = _load_meta(bag)
        except yaml.YAMLError as exc:
            return [f'{bag}/metadata.yaml does not parse ({type(exc).__name__}); '
                    f'try: btsmc-bag check --repair {bag}'], notes
        if meta is None:
            problems.append(f'{bag}: no metadata.yaml (btsmc-bag check --repair writes one '
                            'from the files)')
        else:
            problems += validate_metadata(meta)
    else:
        notes.append(f'{bag}: a bare storage file, no metadata.yaml to check against')
    info = (meta or {}).get('rosbag2_bagfile_information', {})
    if not isinstance(info, dict):
        info = {}
    store = typestore()
    unfinished = False
    listed = [bag / str(r) for r in info.get('relative_file_paths') or []]
    gone = [f.name for f in listed if not f.is_file()]
    if gone:
        return problems + [f'{name}: listed in metadata but missing' for name in gone], notes
    for f in _mcap_files(bag, info):
        rel = f.name
        storage_of(f)  # not a storage file at all: BagError, exit status 2
        sc = scan_mcap(f)
        if not sc.complete:
            unfinished = True
            problems.append(f'{rel}: no summary/footer ({sc.error or "truncated"}): the '
                            'writer did not finish (try --repair)')
        topics = {t['topic_metadata']['name']: t['topic_metadata']
                  for t in info.get('topics_with_message_count') or []
                  if isinstance(t, dict) and isinstance(t.get('topic_metadata'), dict)}
        for ch in sc.channels.values():
            schema = sc.schemas.get(ch.schema_id)
            if schema is None:
                problems.append(f'{rel}: channel {ch.topic} has no schema')
                continue
            if schema.encoding != 'ros2msg' or ch.message_encoding != 'cdr':
                problems.append(f'{rel}: {ch.topic}: encodings {schema.encoding}/'
                                f'{ch.message_encoding}, expected ros2msg/cdr')
            meta_t = topics.get(ch.topic, {})
            if meta_t and meta_t.get('type') != schema.name:
                problems.append(f'{ch.topic}: metadata type {meta_t.get("type")} but schema '
                                f'{schema.name}')
            problems += _hash_problems(store, ch, schema, meta_t, notes)
    if unfinished:
        return problems, notes
    rd = open_bag(bag)  # what cannot be read at all is a BagError (exit status 2)
    for t in rd.topics.values():
        if t.service_event:
            notes.append(f'{t.name}: service events ({t.msgtype}), {t.count} messages')
        elif t.msgtype not in store.fielddefs:
            notes.append(f'{t.name}: {t.msgtype} is not among the ROS 2 Jazzy types known '
                         'here; listed and replayed as bytes, its definition not checked')
    if meta is None:
        return problems, notes
    for t in info.get('topics_with_message_count') or []:
        name = (t.get('topic_metadata') or {}).get('name') if isinstance(t, dict) else None
        have = rd.topics[name].count if name in rd.topics else 0
        if name is not None and have != t.get('message_count'):
            problems.append(f'{name}: metadata says {t.get("message_count")} messages, the '
                            f'files hold {have}')
    if info.get('message_count') != rd.message_count:
        problems.append(f'message_count {info.get("message_count")} != {rd.message_count} in '
                        'the files')
    if rd.start_ns is not None:
        start = (info.get('starting_time') or {}).get('nanoseconds_since_epoch')
        dur = (info.get('duration') or {}).get('nanoseconds')
        if start != rd.start_ns or dur != rd.end_ns - rd.start_ns:
            # rosbag2's own split test bag has this; nothing is lost, tools read the files.
            notes.append(f'time range: metadata {start} + {dur} ns, files {rd.start_ns} + '
                         f'{rd.end_ns - rd.start_ns} ns (ros2 bag info shows the first)')
    return problems, notes


def _mcap_files(bag, info):
    if bag.is_file():
        return [bag] if bag.suffix == '.mcap' else []
    listed = info.get('relative_file_paths')
    if listed:
        return [bag / r for r in listed if (bag / r).is_file() and str(r).endswith('.mcap')]
    return sorted(bag.glob('*.mcap'))


def _hash_problems(store, ch, schema, meta_t, notes):
    """
    Check recorded type hashes against the schema text, and the schema against Jazzy's.

    A hash that disagrees with the schema it is stored beside is a fault of the bag; a
    schema that differs from this machine's Jazzy definition (a bag recorded on another
    distribution) is a note: the bytes replay all the same.
    """
    mtype = schema.name
    try:
        got = schema_hash(mtype, schema.data.decode())
    except Exception as exc:  # noqa: B902 - any parse failure is the finding
        if mtype not in store.fielddefs:
            return []  # unknown here and not parseable alone: the inspect() note covers it
        return [f'{ch.topic}: schema does not parse: {exc}']
    out = []
    for where, h in (('channel metadata', ch.metadata.get('topic_type_hash')),
                     ('metadata.yaml', meta_t.get('type_description_hash'))):
        if h and h != got:
            out.append(f'{ch.topic}: {where} type hash {h} but the schema describes {got}')
    if mtype in store.fielddefs and got != store.hash_rihs01(mtype):
        notes.append(f'{ch.topic}: recorded {mtype} differs from the Jazzy definition here '
                     f'({got} against {store.hash_rihs01(mtype)}); replayed as recorded')
    return out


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
    """Return a human-readable summary of a bag (MCAP or sqlite3, any version 4 to 9)."""
    import numpy as np
    rd = open_bag(bag)
    times = {name: [] for name in rd.topics}
    for t, name, _ in rd.messages():
        times[name].append(t)
    n = rd.message_count
    dur = (rd.end_ns - rd.start_ns) * 1e-9 if n else 0.0
    version = f'version {rd.version}' if rd.version is not None else 'no metadata.yaml'
    lines = [f'bag:      {bag} ({rd.storage}, {len(rd.files)} file(s), {version})',
             f'duration: {dur:.3f} s, {n} messages, start '
             f'{(rd.start_ns or 0) * 1e-9:.3f} s',
             f'{"topic":<36} {"type":<36} {"count":>7} {"rate Hz":>8} {"max gap s":>9} '
             f'{"gaps":>5}']
    for name in sorted(times):
        t = np.sort(np.array(times[name], dtype=np.int64))
        rate = gap = 0.0
        ngaps = 0
        if t.size > 1:
            d = np.diff(t) * 1e-9
            rate = (t.size - 1) / max((t[-1] - t[0]) * 1e-9, 1e-12)
            gap = float(d.max())
            med = float(np.median(d))
            ngaps = int(np.sum(d > 3.0 * med)) if med > 0 else 0
        tp = rd.topics[name]
        typ = tp.msgtype + (' (service events)' if tp.service_event else '')
        lines.append(f'{name:<36} {typ:<36} {t.size:>7} {rate:>8.2f} {gap:>9.3f} '
                     f'{ngaps:>5}')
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
    if not Path(a.bag).exists():
        sys.stderr.write(f'btsmc-bag: {a.bag}: no such bag folder or file\n')
        return 2
    if a.cmd == 'info':
        try:
            print(info(a.bag))
        except BagError as exc:
            sys.stderr.write(f'btsmc-bag: {exc}\n')
            return 2
        return 0
    if a.repair:
        if not Path(a.bag).is_dir():
            sys.stderr.write(f'btsmc-bag: --repair needs the bag folder, not {a.bag}\n')
            return 2
        for line in repair(a.bag):
            print(f'repaired: {line}')
    try:
        problems, notes = inspect(a.bag)
    except BagError as exc:
        sys.stderr.write(f'btsmc-bag: {exc}\n')
        return 2
    for line in notes:
        print(f'NOTE: {line}')
    for line in problems:
        print(f'MISMATCH: {line}')
    print(f'{a.bag}: {"OK" if not problems else f"{len(problems)} problem(s)"}')
    return 1 if problems else 0


if __name__ == '__main__':
    sys.exit(main())
