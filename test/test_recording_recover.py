"""
Crash recovery of run logs: truncation at any byte, corrupt and foreign inputs.

A real SIGKILL and its recovery: test_sim_node_record.py (the node, then ``recover``) and
test_recording_signals.py (what the recorder said was durable survives, at most 1 s lost).
"""

from pathlib import Path

from mcap.reader import make_reader
from para2body_ros.recording import RunRecorder
from para2body_ros.recording.bag import read_metadata_yaml
from para2body_ros.recording.errors import RecordingError
from para2body_ros.recording.recover import recover, seal_in_place
import pytest
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from std_msgs.msg import Float64, String

STEP_NS = 10_000_000


def _record_run(record_dir, name='run', steps=600, **kwargs):
    """Record `steps` steps of two topics; message i of /x carries float(i)."""
    chunk_ns = kwargs.pop('chunk_duration_ns', 500_000_000)
    rec = RunRecorder(record_dir, name, chunk_duration_ns=chunk_ns, **kwargs)
    rec.add_topic('/x', 'std_msgs/msg/Float64')
    rec.add_topic('/s', 'std_msgs/msg/String')
    rec.add_metadata('config', {'k': 'v'})
    for i in range(steps):
        rec.write('/x', serialize_message(Float64(data=float(i))), i * STEP_NS)
        if i % 3 == 0:
            rec.write('/s', serialize_message(String(data=f'step {i}')), i * STEP_NS)
    assert rec.close()
    return rec


def _read_all(path):
    """Read a file with the indexed mcap reader; return (summary, [(topic, log_time, data)])."""
    with open(path, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        messages = [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages()]
    assert summary.statistics.message_count == len(messages)
    assert all(i.compression == 'zstd' and i.message_index_offsets
               for i in summary.chunk_indexes)
    return summary, messages


def _rosbags_count(path):
    with AnyReader([Path(path)]) as reader:
        count = 0
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            count += 1
        return count


def _recover_cli(run, *args):
    """Run ``recover`` with ``run_exe`` (a real process) or ``run_main`` (in this process)."""
    return run(['recover', *map(str, args)])


def test_truncation_at_any_byte_keeps_every_complete_chunk(tmp_path):
    rec = _record_run(tmp_path / 'runs')
    original = rec.mcap_path.read_bytes()
    summary, messages = _read_all(rec.mcap_path)
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 10
    by_time = sorted(messages, key=lambda m: (m[1], m[0]))
    # Before the header is complete there is nothing to recover (see the bad-input tests).
    header_end = 8 + 9 + int.from_bytes(original[9:17], 'little')
    cuts = sorted({c.chunk_start_offset + c.chunk_length + d for c in chunks for d in (-1, 0, 1)}
                  | set(range(header_end, len(original), 997)) | {len(original)})
    for cut in cuts:
        src = tmp_path / f'cut_{cut}.mcap'
        src.write_bytes(original[:cut])
        out = tmp_path / f'out_{cut}.mcap'
        complete = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
        kept = sum(1 for m in messages if any(
            c.message_start_time <= m[1] <= c.message_end_time for c in complete))
        if kept == 0:
            # Cut inside the first chunk: no message to keep, so nothing is written.
            with pytest.raises(RecordingError, match='nothing to recover'):
                recover(src, out)
            assert not out.exists() and src.read_bytes() == original[:cut]
            src.unlink()
            continue
        result = recover(src, out)
        assert result.messages == kept, f'cut at {cut}'
        assert not result.corrupt
        _, got = _read_all(out)
        assert sorted(got, key=lambda m: (m[1], m[0])) == by_time[:kept], f'cut at {cut}'
        src.unlink()
        out.unlink()


def test_seal_in_place_adds_missing_message_indexes(tmp_path):
    rec = _record_run(tmp_path / 'runs')
    summary, messages = _read_all(rec.mcap_path)
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    third = chunks[2]
    # The writer died between a chunk and its message indexes.
    cut = third.chunk_start_offset + third.chunk_length
    path = tmp_path / 'sealed.mcap'
    path.write_bytes(rec.mcap_path.read_bytes()[:cut])
    sealed = seal_in_place(path)
    got_summary, got = _read_all(path)
    assert len(got_summary.chunk_indexes) == 3
    assert sealed.message_count == len(got) == sum(
        1 for m in messages if m[1] <= third.message_end_time)
    assert _rosbags_count(path) == len(got)
    size = path.stat().st_size
    assert seal_in_place(path).message_count == len(got)  # already sealed: unchanged
    assert path.stat().st_size == size


def test_recover_bag_in_place_regenerates_metadata_yaml(tmp_path, run_exe):
    rec = _record_run(tmp_path / 'runs')
    data = rec.mcap_path.read_bytes()
    (rec.bag_dir / 'metadata.yaml').unlink()
    rec.mcap_path.write_bytes(data[:len(data) * 2 // 3])
    done = _recover_cli(run_exe, rec.bag_dir).check()
    assert 'kept' in done.stdout and 'metadata.yaml' in done.stdout
    kept = int(done.stdout.split('kept ')[1].split()[0])
    assert kept > 0
    assert (rec.bag_dir / 'run_0.mcap.orig').read_bytes() == data[:len(data) * 2 // 3]
    meta = read_metadata_yaml(rec.bag_dir)
    assert meta['message_count'] == kept
    assert meta['relative_file_paths'] == ['run_0.mcap']
    assert _rosbags_count(rec.bag_dir) == kept == _rosbags_count(rec.mcap_path)
    with open(rec.mcap_path, 'rb') as f:
        names = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert names['config'] == {'k': 'v'} and 'rosbag2' in names


def test_recover_complete_file_keeps_everything(tmp_path, run_main):
    rec = _record_run(tmp_path / 'runs', steps=50)
    out = tmp_path / 'copy'
    done = _recover_cli(run_main, rec.bag_dir, out).check()
    assert 'input was complete' in done.stdout
    _, before = _read_all(rec.mcap_path)
    _, after = _read_all(out / 'copy_0.mcap')
    assert sorted(before) == sorted(after)
    assert read_metadata_yaml(out)['message_count'] == len(before)


def _one_line_error(done, status):
    assert done.returncode == status, str(done)
    assert 'Traceback' not in done.stderr, str(done)
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('recover: '), str(done)
    return lines[0]


@pytest.mark.parametrize('content, reason', [
    (b'', 'is empty'),
    (b'\x89MCA', 'truncated inside the MCAP magic'),
    (b'name,value\nmass,100\n', 'not an MCAP file'),
    (b'\x89MCAP0\r\n\x01\x04', 'truncated before its MCAP header'),
    (b'\x89MCAP0\r\n\x05\x00\x00\x00\x00\x00\x00\x00\x00', 'no header record'),
])
def test_bad_inputs_exit_non_zero_with_one_line(tmp_path, run_main, content, reason):
    path = tmp_path / 'bad.mcap'
    path.write_bytes(content)
    line = _one_line_error(_recover_cli(run_main, path, tmp_path / 'out.mcap'), 1)
    assert reason in line
    assert not (tmp_path / 'out.mcap').exists()


def test_missing_input_exits_non_zero(tmp_path, run_main):
    line = _one_line_error(_recover_cli(run_main, tmp_path / 'nothing.mcap'), 1)
    assert 'does not exist' in line


def test_a_corrupt_middle_chunk_is_skipped_and_the_rest_kept(tmp_path, run_main):
    """A bad chunk is skipped by its record length; every other chunk is kept; exit 2."""
    rec = _record_run(tmp_path / 'runs')
    summary, messages = _read_all(rec.mcap_path)
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) > 6
    data = bytearray(rec.mcap_path.read_bytes())
    bad = chunks[4]
    middle = bad.chunk_start_offset + bad.chunk_length // 2
    data[middle] ^= 0xFF
    data = data[:chunks[-1].chunk_start_offset + 20]  # and killed inside the last chunk
    path = tmp_path / 'corrupt.mcap'
    path.write_bytes(bytes(data))
    out = tmp_path / 'out.mcap'
    line = _one_line_error(_recover_cli(run_main, path, out), 2)
    in_bad = [m for m in messages
              if bad.message_start_time <= m[1] <= bad.message_end_time]
    kept = [m for m in messages if m[1] < chunks[-1].message_start_time and m not in in_bad]
    assert f'kept {len(kept)} messages' in line, line
    assert f'skipped 1 corrupt chunk ({len(in_bad)} messages lost)' in line, line
    _, got = _read_all(out)
    assert got == kept
    result = recover(path, tmp_path / 'again.mcap')
    assert (result.skipped_chunks, result.skipped_messages) == (1, len(in_bad))
    assert not result.corrupt and result.messages == len(kept)


def test_a_corrupt_first_chunk_loses_only_what_needs_it(tmp_path):
    """Messages whose channel was defined only in a skipped chunk are counted as lost."""
    rec = _record_run(tmp_path / 'runs')
    summary, messages = _read_all(rec.mcap_path)
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    data = bytearray(rec.mcap_path.read_bytes())
    data[chunks[0].chunk_start_offset + chunks[0].chunk_length // 2] ^= 0xFF
    path = tmp_path / 'corrupt.mcap'
    path.write_bytes(bytes(data))
    result = recover(path, tmp_path / 'out.mcap')
    _, got = _read_all(result.output)
    assert result.skipped_chunks == 1 and not result.corrupt
    assert result.messages == len(got) and result.messages + result.skipped_messages == len(
        messages)
    assert _rosbags_count(result.output) == len(got)
