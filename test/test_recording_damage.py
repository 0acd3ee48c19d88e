"""recover on damaged copies of a real run log: what it keeps, one-line errors, a seeded fuzzer."""

import collections
import contextlib
import io
from pathlib import Path
import random
import shutil
import signal
import subprocess
import sys

from helpers.run_log_samples import record_node_run
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import breakup_chunk, StreamReader
from mcap.writer import CompressionType, IndexType, Writer
from para2body_ros.recording import recover as recover_module
from para2body_ros.recording.bag import METADATA_FILENAME, read_metadata_yaml
import pytest
from rosbags.highlevel import AnyReader

NAME = 'drop'


class Sample:
    """A real run log and, from mcap's own reader, the messages of each of its chunks."""

    def __init__(self, bag):
        self.bag = bag
        self.mcap = bag / f'{NAME}_0.mcap'
        self.data = self.mcap.read_bytes()
        self.meta = (bag / METADATA_FILENAME).read_bytes()
        with open(self.mcap, 'rb') as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            self.all = collections.Counter(
                (c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages())
            topics = {i: c.topic for i, c in summary.channels.items()}
            self.chunks = []  # (start, end, Counter of messages)
            for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                f.seek(index.chunk_start_offset)
                chunk = next(StreamReader(f, skip_magic=True, emit_chunks=True).records)
                messages = collections.Counter(
                    (topics[m.channel_id], m.log_time, m.data)
                    for m in breakup_chunk(chunk) if isinstance(m, Message))
                self.chunks.append((index.chunk_start_offset,
                                    index.chunk_start_offset + index.chunk_length, messages))
        assert len(self.chunks) >= 6 and sum(self.all.values()) > 5000
        self.data_end = summary.chunk_indexes and max(
            c.message_index_offsets and max(c.message_index_offsets.values())
            for c in summary.chunk_indexes)
        self.header_end = 8 + 9 + int.from_bytes(self.data[9:17], 'little')

    def messages_of(self, *chunks):
        total = collections.Counter()
        for k in chunks:
            total += self.chunks[k][2]
        return total

    def write_bag(self, where, data, metadata=True):
        """Write a bag directory holding ``data`` as its MCAP file; return its path."""
        bag = where / NAME
        bag.mkdir(parents=True)
        (bag / f'{NAME}_0.mcap').write_bytes(bytes(data))
        if metadata:
            (bag / METADATA_FILENAME).write_bytes(self.meta)
        return bag


@pytest.fixture(scope='module')
def sample(tmp_path_factory):
    record_dir = tmp_path_factory.mktemp('runs')
    run = record_node_run(record_dir, t_end=15.0)
    # Rename the node's bag to NAME (directory, file and metadata.yaml), so damaged copies
    # have predictable names.
    bag = record_dir / NAME
    run.bag_dir.rename(bag)
    (bag / run.mcap_path.name).rename(bag / f'{NAME}_0.mcap')
    meta = bag / METADATA_FILENAME
    meta.write_text(meta.read_text().replace(run.bag_dir.name, NAME))
    return Sample(bag)


def _read(path):
    """Read a recovered file with mcap's indexed reader; return its messages as a Counter."""
    with open(path, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        got = collections.Counter((c.topic, m.log_time, m.data)
                                  for _, c, m in reader.iter_messages())
    assert summary.statistics.message_count == sum(got.values())
    return got


def _rosbags_count(bag):
    with AnyReader([Path(bag)]) as reader:
        count = 0
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            count += 1
        return count


def _run(*args):
    """Run recover's main in this process; return (exit status, the one line it printed)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = recover_module.main([str(a) for a in args])
    lines = (out.getvalue() + err.getvalue()).strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('recover: '), lines
    assert (status == 0) == bool(out.getvalue()), (status, lines)
    return status, lines[0]


def test_a_flipped_byte_in_the_first_chunk_keeps_every_other_chunk(sample, tmp_path):
    data = bytearray(sample.data)
    start, end, lost = sample.chunks[0]
    data[(start + end) // 2] ^= 0x01
    bag = sample.write_bag(tmp_path / 'complete', data)
    status, line = _run(bag, tmp_path / 'out')
    assert status == 2, line
    expected = sample.all - lost
    assert f'kept {sum(expected.values())} messages' in line, line
    assert f'skipped 1 corrupt chunk ({sum(lost.values())} messages lost)' in line, line
    assert 'channels taken from the summary' in line, line
    assert _read(tmp_path / 'out' / 'out_0.mcap') == expected
    assert _rosbags_count(tmp_path / 'out') == sum(expected.values())


def test_channels_of_a_damaged_first_chunk_come_from_metadata_yaml(sample, tmp_path):
    """Killed before the summary, and the only channel records damaged: metadata.yaml."""
    data = bytearray(sample.data[:sample.chunks[-1][1]])
    start, end, lost = sample.chunks[0]
    data[start + 200] ^= 0x80
    bag = sample.write_bag(tmp_path / 'killed', data)
    status, line = _run(bag)
    assert status == 2, line
    assert 'channels taken from metadata.yaml' in line, line
    expected = sample.all - lost
    assert _read(bag / f'{NAME}_0.mcap') == expected
    assert read_metadata_yaml(bag)['message_count'] == sum(expected.values())
    assert _rosbags_count(bag) == sum(expected.values())
    # Without metadata.yaml nothing defines them: said, counted as lost, and as nothing is
    # kept, nothing is written (exit 1).
    bare = tmp_path / 'bare.mcap'
    bare.write_bytes(bytes(data))
    status, line = _run(bare, tmp_path / 'bare_out.mcap')
    assert status == 1 and 'nothing to recover' in line and 'no complete message' in line, line
    assert f'({sum(lost.values())} messages lost)' in line, line
    assert f'{sum(expected.values())} messages of undefined channels lost' in line, line
    assert not (tmp_path / 'bare_out.mcap').exists()


@pytest.mark.parametrize('byte', range(1, 9))
def test_a_flipped_byte_in_a_chunk_length_loses_nothing(sample, tmp_path, byte):
    data = bytearray(sample.data)
    start = sample.chunks[2][0]
    data[start + byte] ^= 0xFF
    bag = sample.write_bag(tmp_path / 'in', data)
    status, line = _run(bag, tmp_path / 'out')
    assert status == 0, line
    assert f'kept {sum(sample.all.values())} messages' in line, line
    assert 'input was complete' in line and '1 damaged chunk record header repaired' in line
    assert _read(tmp_path / 'out' / 'out_0.mcap') == sample.all
    # The same without a summary to help (killed before the end): resynchronised too.
    cut = sample.write_bag(tmp_path / 'cut', data[:sample.chunks[-1][1]])
    status, line = _run(cut)
    assert status == 0, line
    assert _read(cut / f'{NAME}_0.mcap') == sample.all


def test_a_bad_record_header_in_a_complete_file_loses_nothing_after_it(sample, tmp_path):
    data = bytearray(sample.data)
    data[sample.chunks[2][0]] = 0xFF  # a chunk's opcode
    after = sample.chunks[3][1]  # the first message index after chunk 3: opcode and length
    data[after:after + 9] = b'\xee' * 9
    bag = sample.write_bag(tmp_path / 'in', data)
    status, line = _run(bag, tmp_path / 'out')
    assert status == 2, line  # the damaged message index held nothing but was skipped
    assert 'skipped' in line and 'corrupt chunk' not in line, line
    assert _read(tmp_path / 'out' / 'out_0.mcap') == sample.all


def test_a_zeroed_chunk_start_loses_that_chunk_only(sample, tmp_path):
    data = bytearray(sample.data)
    start, _, lost = sample.chunks[3]
    data[start:start + 64] = bytes(64)
    bag = sample.write_bag(tmp_path / 'in', data)
    status, line = _run(bag, tmp_path / 'out')
    assert status == 2, line
    assert f'skipped 1 corrupt chunk ({sum(lost.values())} messages lost)' in line, line
    assert _read(tmp_path / 'out' / 'out_0.mcap') == sample.all - lost


@pytest.mark.parametrize('damage', ['magic', 'header opcode', 'header length', 'header zeroed'])
def test_a_damaged_header_gives_one_line_and_keeps_every_message(sample, tmp_path, damage):
    data = bytearray(sample.data)
    if damage == 'magic':
        data[1] ^= 0x20
    elif damage == 'header opcode':
        data[8] = 0x7F
    elif damage == 'header length':
        data[9:17] = b'\xff' * 8
    else:
        data[8:sample.header_end] = bytes(sample.header_end - 8)
    bag = sample.write_bag(tmp_path / 'in', data)
    status, line = _run(bag, tmp_path / 'out')
    assert status == 2, line
    assert ('damaged MCAP magic' if damage == 'magic' else 'damaged MCAP header') in line, line
    assert _read(tmp_path / 'out' / 'out_0.mcap') == sample.all
    assert _rosbags_count(tmp_path / 'out') == sum(sample.all.values())


def _recompressed(sample, path, compression):
    """Write the sample's messages again with another chunk compression."""
    with open(sample.mcap, 'rb') as f, open(path, 'wb') as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        writer = Writer(out, chunk_size=64 * 1024, compression=compression,
                        index_types=IndexType.ALL)
        writer.start(profile='ros2', library='test')
        for schema in summary.schemas.values():
            writer.register_schema(schema.name, schema.encoding, schema.data)
        for channel in summary.channels.values():
            writer.register_channel(channel.topic, channel.message_encoding, channel.schema_id,
                                    channel.metadata)
        for _, channel, m in reader.iter_messages(log_time_order=False):
            writer.add_message(channel.id, m.log_time, m.data, m.publish_time, m.sequence)
        writer.finish()
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert {c.compression for c in summary.chunk_indexes} == {
        'lz4' if compression == CompressionType.LZ4 else ''}
    return summary


@pytest.mark.parametrize('compression', [CompressionType.LZ4, CompressionType.NONE],
                         ids=['lz4', 'none'])
def test_every_chunk_compression_of_the_spec_is_read(sample, tmp_path, compression):
    path = tmp_path / 'other.mcap'
    summary = _recompressed(sample, path, compression)
    status, line = _run(path, tmp_path / 'out.mcap')
    assert status == 0 and 'input was complete' in line, line
    assert _read(tmp_path / 'out.mcap') == sample.all
    # Killed mid-run: every complete chunk is kept.
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    cut = chunks[len(chunks) // 2]
    data = path.read_bytes()[:cut.chunk_start_offset + cut.chunk_length]
    killed = tmp_path / 'killed.mcap'
    killed.write_bytes(data)
    status, line = _run(killed, tmp_path / 'killed_out.mcap')
    assert status == 0, line
    expected = collections.Counter()
    with contextlib.suppress(EOFError, McapError):
        topics = {}
        for record in StreamReader(io.BytesIO(data)).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Message):
                expected[(topics[record.channel_id], record.log_time, record.data)] += 1
    assert sum(expected.values()) > 1000
    assert _read(tmp_path / 'killed_out.mcap') == expected


@contextlib.contextmanager
def _tmpfs(path, size):
    """Mount a small tmpfs at path, or skip the test where mounting is not permitted."""
    path.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs', str(path)],
                          capture_output=True, text=True, check=False)
    if done.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {done.stderr.strip()}')
    try:
        yield path
    finally:
        subprocess.run(['umount', '-l', str(path)], check=False)


def test_recover_in_place_on_a_full_disk_keeps_the_original(sample, tmp_path, run_exe):
    killed = sample.data[:sample.chunks[-1][1]]
    with _tmpfs(tmp_path / 'small', '1m') as small:
        bag = sample.write_bag(small, killed, metadata=False)
        filler = small / 'filler'
        with open(filler, 'wb', buffering=0) as f, contextlib.suppress(OSError):
            while True:
                f.write(bytes(4096))
        done = run_exe([sys.executable, '-m', 'para2body_ros.recording.recover', str(bag)])
        assert done.returncode == 1, str(done)
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and 'Traceback' not in done.stderr, str(done)
        assert 'no space left' in lines[0] and 'is unchanged' in lines[0], lines[0]
        assert f'recover {bag / f"{NAME}_0.mcap"} OUT' in lines[0], lines[0]
        assert sorted(p.name for p in bag.iterdir()) == [f'{NAME}_0.mcap']
        assert (bag / f'{NAME}_0.mcap').read_bytes() == killed
        # The suggested way out works.
        out = tmp_path / 'out.mcap'
        status, line = _run(bag / f'{NAME}_0.mcap', out)
        assert status == 0, line
        assert _read(out) == sample.all


# ------------------------------------------------------------------ the fuzzer

def _damage(rng, sample):
    """
    Return a damaged copy of the sample log and where each chunk now is (None if touched).

    Each copy gets one to three damages: flipped bytes, a truncation, a zeroed range or
    inserted garbage, anywhere or at a record boundary.
    """
    data = bytearray(sample.data)
    chunks = [(s, e) for s, e, _ in sample.chunks]
    truncated = False
    for _ in range(rng.randint(1, 3)):
        kind = rng.choice(['flip', 'flip', 'truncate', 'zero', 'insert'])
        if rng.random() < 0.4 and chunks:
            at = rng.choice([c for c in chunks if c] or [(8, 9)])[rng.randint(0, 1)]
            at = min(len(data) - 1, at + rng.randint(-12, 12))
        else:
            at = rng.randrange(len(data))
        if kind == 'flip':
            n = rng.randint(1, 4)
            for k in range(n):
                if at + k < len(data):
                    data[at + k] ^= rng.randint(1, 255)
            span = (at, at + n)
        elif kind == 'truncate':
            del data[at:]
            truncated = True
            span = (at, 1 << 62)
        elif kind == 'zero':
            n = rng.choice([1, 8, 64, 500, 3000])
            data[at:at + n] = bytes(len(data[at:at + n]))
            span = (at, at + n)
        else:
            n = rng.choice([1, 9, 100, 2000])
            garbage = (bytes(rng.getrandbits(8) for _ in range(n)) if rng.random() < 0.5
                       else sample.data[rng.randrange(len(sample.data) - n):][:n])
            data[at:at] = garbage
            chunks = [None if c is None or c[0] < at < c[1] else
                      (c[0] + n, c[1] + n) if at <= c[0] else c for c in chunks]
            continue
        chunks = [None if c is None or (span[0] < c[1] and c[0] < span[1]) else c
                  for c in chunks]
    return data, chunks, truncated


class _HangError(Exception):
    pass


def _alarm(signum, frame):
    raise _HangError()


def test_fuzzed_damage_never_crashes_hangs_or_loses_an_intact_chunk(sample, tmp_path):
    rng = random.Random(20261214)
    old = signal.signal(signal.SIGALRM, _alarm)
    outcomes = collections.Counter()
    try:
        for case in range(40):
            data, chunks, truncated = _damage(rng, sample)
            where = tmp_path / f'case{case}'
            bag = sample.write_bag(where, data)
            intact = sample.messages_of(*[k for k, c in enumerate(chunks) if c is not None])
            signal.alarm(20)
            try:
                status, line = _run(bag, where / 'out')
            except _HangError:
                pytest.fail(f'case {case}: recover hung')
            finally:
                signal.alarm(0)
            outcomes[status] += 1
            if status == 1:
                assert not intact, f'case {case}: {line}'
                assert not (where / 'out').exists()
                continue
            assert status in (0, 2), line
            got = _read(where / 'out' / 'out_0.mcap')
            assert not got - sample.all, f'case {case}: a message that was never written'
            assert not intact - got, f'case {case}: an intact chunk lost: {line}'
            if status == 0 and not truncated:
                assert got == sample.all, f'case {case}: a silent loss: {line}'
            shutil.rmtree(where)
    finally:
        signal.signal(signal.SIGALRM, old)
    assert outcomes[2] >= 15 and outcomes[0] >= 5, outcomes
