"""
rosbag2 (version 9) writer with MCAP storage, without ROS: plain files any tool reads.

A bag is a folder holding metadata.yaml (rosbag2 format version 9) and one or more
`<folder>_<i>.mcap` files with ros2msg schemas, cdr channels carrying the offered QoS and
the RIHS01 type hash (as rosbag2's MCAP plugin writes them), and a `rosbag2` metadata
record. Messages are written as the serialized bytes they arrived as.

Robustness: metadata.yaml is written when the bag opens and again on close; ``flush()``
closes the chunk in progress, so a killed writer leaves every flushed chunk readable
(``btsmc-bag check --repair`` then rebuilds the summary and metadata). Files split by
size or duration when asked.
"""

from dataclasses import dataclass
import io
from pathlib import Path

from mcap.writer import CompressionType, Writer
from rosbags.typesys import get_typestore, Stores
import yaml

ROS_DISTRO = 'jazzy'
_TYPESTORE = None


def typestore():
    """Return the ROS 2 Jazzy message definitions and type hashes (rosbags)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def qos_dict(reliability='reliable', durability='volatile', history='keep_last', depth=10):
    """Return one offered-QoS entry in rosbag2 v9 metadata form."""
    inf = {'sec': 9223372036, 'nsec': 854775807}  # RMW_DURATION_INFINITE
    return {'history': history, 'depth': depth, 'reliability': reliability,
            'durability': durability, 'deadline': dict(inf), 'lifespan': dict(inf),
            'liveliness': 'automatic', 'liveliness_lease_duration': dict(inf),
            'avoid_ros_namespace_conventions': False}


@dataclass
class TopicRecord:
    """One topic of a bag: name, type, offered QoS, RIHS01 hash, definition, count."""

    name: str
    msgtype: str
    qos: list
    type_hash: str
    msgdef: str
    count: int = 0
    channel: int = None


class BagWriter:
    """
    Write a rosbag2 v9 MCAP bag.

    Parameters
    ----------
    path : str or Path
        The bag folder; it must not exist.
    compression : str
        MCAP chunk compression: 'zstd', 'lz4' or 'none'.
    chunk_size : int
        Bytes per MCAP chunk (a killed writer loses at most the unfinished chunk).
    split_size : int
        Start a new .mcap file past this many bytes (0: never).
    split_duration : float
        Start a new .mcap file past this many seconds of messages (0: never).

    """

    def __init__(self, path, compression='zstd', chunk_size=256 * 1024, split_size=0,
                 split_duration=0.0):
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f'{self.path} exists already: not overwriting a bag')
        self.path.mkdir(parents=True)
        self.compression = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                            'none': CompressionType.NONE}[compression]
        self.chunk_size = int(chunk_size)
        self.split_size = int(split_size)
        self.split_ns = int(split_duration * 1e9)
        self.topics = {}
        self.custom_data = None
        self.files = []  # dicts: path, start, end, count
        self._writer = None
        self._stream = None
        self._open_file()
        self.write_metadata()

    # -- files ---------------------------------------------------------------------------
    def _open_file(self):
        name = f'{self.path.name}_{len(self.files)}.mcap'
        self._stream = open(self.path / name, 'wb')
        self._writer = Writer(self._stream, chunk_size=self.chunk_size,
                              compression=self.compression)
        self._writer.start(profile='ros2', library='btsmc_ros')
        self._schemas = {}
        self.files.append({'path': name, 'start': None, 'end': None, 'count': 0})
        for t in self.topics.values():
            self._register(t)

    def _register(self, t):
        if t.msgtype not in self._schemas:
            self._schemas[t.msgtype] = self._writer.register_schema(
                name=t.msgtype, encoding='ros2msg', data=t.msgdef.encode())
        meta = {'offered_qos_profiles': yaml.safe_dump(t.qos, sort_keys=False),
                'topic_type_hash': t.type_hash}
        t.channel = self._writer.register_channel(topic=t.name, message_encoding='cdr',
                                                  schema_id=self._schemas[t.msgtype],
                                                  metadata=meta)

    def _close_file(self):
        info = self.metadata()['rosbag2_bagfile_information']
        self._writer.add_metadata('rosbag2', {
            'serialized_metadata': yaml.safe_dump(info, sort_keys=False),
            'ros_distro': ROS_DISTRO})
        self._writer.finish()
        self._stream.close()

    # -- writing -------------------------------------------------------------------------
    def add_topic(self, name, msgtype, qos=None):
        """Declare a topic (absolute name, type like 'nav_msgs/msg/Odometry')."""
        if name in self.topics:
            return
        ts = typestore()
        if msgtype not in ts.fielddefs:
            raise KeyError(f'message type {msgtype} is not a ROS 2 Jazzy type known here')
        msgdef, _ = ts.generate_msgdef(msgtype, ros_version=2)
        t = TopicRecord(name, msgtype, qos or [qos_dict()], ts.hash_rihs01(msgtype), msgdef)
        self.topics[name] = t
        self._register(t)

    def write(self, topic, t_ns, data):
        """Append one serialized (CDR) message received at t_ns (int nanoseconds)."""
        t = self.topics[topic]
        f = self.files[-1]
        if f['count'] and ((self.split_size and self._stream.tell() >= self.split_size) or (
                self.split_ns and t_ns - f['start'] >= self.split_ns)):
            self._close_file()
            self._open_file()
            f = self.files[-1]
        self._writer.add_message(t.channel, log_time=t_ns, data=bytes(data), publish_time=t_ns)
        t.count += 1
        f['count'] += 1
        f['start'] = t_ns if f['start'] is None else min(f['start'], t_ns)
        f['end'] = t_ns if f['end'] is None else max(f['end'], t_ns)

    def flush(self):
        """
        Close the chunk in progress and hand everything to the OS.

        The recorder calls it twice a second, so a killed recorder loses at most that.
        No fsync: a killed process keeps what the OS has; fsync would stall the recorder's
        callbacks on a slow disk and only matters for a power cut.
        """
        self._writer.flush()

    def close(self):
        """Finish the MCAP file (summary, index) and write the final metadata.yaml."""
        if self._writer is None:
            return
        self._close_file()
        self._writer = None
        self.write_metadata()

    # -- metadata ------------------------------------------------------------------------
    def metadata(self):
        """Return the rosbag2 v9 metadata as a dict."""
        return build_metadata(list(self.topics.values()), self.files, self.custom_data)

    def write_metadata(self):
        """Write metadata.yaml atomically."""
        write_metadata(self.path, self.metadata())


def build_metadata(topics, files, custom_data=None):
    """Build rosbag2 v9 metadata from topic records and file records."""
    starts = [f['start'] for f in files if f['start'] is not None]
    ends = [f['end'] for f in files if f['end'] is not None]
    start = min(starts) if starts else 0
    duration = (max(ends) - start) if ends else 0
    return {'rosbag2_bagfile_information': {
        'version': 9,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(t.count for t in topics),
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.msgtype,
                                'serialization_format': 'cdr',
                                'offered_qos_profiles': t.qos,
                                'type_description_hash': t.type_hash},
             'message_count': t.count} for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f['path'] for f in files],
        'files': [{'path': f['path'],
                   'starting_time': {'nanoseconds_since_epoch': f['start'] or 0},
                   'duration': {'nanoseconds': (f['end'] or 0) - (f['start'] or 0)},
                   'message_count': f['count']} for f in files],
        'custom_data': custom_data,
        'ros_distro': ROS_DISTRO,
    }}


def write_metadata(path, meta):
    """Write metadata.yaml into the bag folder ``path`` atomically."""
    buf = io.StringIO()
    yaml.safe_dump(meta, buf, sort_keys=False)
    tmp = Path(path) / 'metadata.yaml.tmp'
    tmp.write_text(buf.getvalue())
    tmp.replace(Path(path) / 'metadata.yaml')
