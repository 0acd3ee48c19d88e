"""
Run logs written by ``sim_node`` itself, for the replay and analyze tests.

:func:`record_node_run` runs :class:`~para2body_ros.ros.sim_node.SimNode` in this process,
paused (lockstep), and steps it through its ``step`` service from a peer node until the cargo
lands or a sim time is reached; the node records the run to a temporary ``record_dir``, so a
fixture log is exactly what the node writes. :func:`physics_truth` gives the physics core's own
numbers for the same drop, to compare ``analyze`` with. :func:`rewrite_log` copies a log with
parts left out (a topic, a metadata record, the metadata index), for the fallbacks.
"""

from dataclasses import dataclass
import math
from pathlib import Path

from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer
from para2body_ros.physics import EventKind, Phase, Simulator, table1
from para2body_ros.recording import qos
from para2body_ros.recording.schemas import message_definition
from para2body_ros.ros import conversions
from para2body_ros.ros.sim_node import SimNode
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger

STEP_S = 0.001
"""The node's default ``step_size_s``."""


@dataclass(frozen=True)
class RecordedRun:
    """A bag directory the node wrote, and its MCAP file."""

    bag_dir: Path
    mcap_path: Path


def record_node_run(record_dir, *, t_end=None, trigger_s=0.5, max_t=300.0, stop_on_landing=True,
                    **parameters):
    """
    Record one run of ``sim_node`` (in this process, lockstep) and return its log.

    :param record_dir: the node's ``record_dir`` (the bag directory is created in it).
    :param t_end: stop at this sim time, in s (default: when the cargo has landed).
    :param trigger_s: sim time one ``step`` call advances, in s.
    :param max_t: give up (fail) past this sim time.
    :param stop_on_landing: stop when the node's phase is ``landed`` (``False``: at ``t_end``;
        a stick's phase is its first bundle's).
    :param parameters: further node parameters (``auto_release_time=0.5``...); by default
        ``exit_on_landing`` is true, as for a single drop from ``ros2 run``, so that the log
        ends with the state at ground contact.
    :returns: a :class:`RecordedRun`.
    """
    step = parameters.get('step_size_s', STEP_S)
    values = {'start_paused': True, 'record_dir': str(record_dir), 'exit_on_landing': True,
              'steps_per_trigger': max(1, round(trigger_s / step)), **parameters}
    context = rclpy.Context()
    rclpy.init(context=context)
    node = SimNode(context=context,
                   parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])
    peer = rclpy.create_node('fixture_stepper', context=context)
    client = peer.create_client(Trigger, 'step')
    phases = []
    peer.create_subscription(String, 'phase', lambda msg: phases.append(msg.data),
                             qos.LATCHED_STATE.to_rclpy())
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(peer)
    try:
        assert client.wait_for_service(timeout_sec=30.0), 'no step service'
        t = 0.0
        while True:
            future = client.call_async(Trigger.Request())
            executor.spin_until_future_complete(future, timeout_sec=60.0)
            answer = future.result()
            assert answer is not None and answer.success, answer
            t += values['steps_per_trigger'] * step
            # The step answer names the phase; the latched phase topic says it too.
            landed = stop_on_landing and ('phase landed' in answer.message
                                          or phases[-1:] == ['landed'])
            if (t_end is not None and t >= t_end - 0.5 * step) or landed:
                break
            assert t < max_t, f'no landing by t = {t} s: {answer.message}'
    finally:
        executor.shutdown()
        peer.destroy_node()
        node.destroy_node()  # finishes the log
        rclpy.shutdown(context=context)
    (bag_dir,) = Path(record_dir).iterdir()
    (mcap_path,) = bag_dir.glob('*.mcap')
    return RecordedRun(bag_dir, mcap_path)


@dataclass
class Truth:
    """The physics core's numbers for a drop (sim time, SI, map frame)."""

    events: dict
    peak_tension: float = 0.0
    peak_tension_time: float = math.nan
    theta_max: float = -math.inf
    cargo_weight: float = math.nan


def physics_truth(case=1, release_altitude=457.2, release_time=1.0, step=STEP_S):
    """
    Return the :class:`Truth` of a drop run by the bare physics core, as the node runs it.

    Released and cut at the step boundary of ``release_time``; peak tension over step ends and
    events (not ground contact), theta max over step ends from release to equilibrium.
    """
    config = table1.case(case)
    sim = Simulator(config, released=False, initial_altitude=release_altitude)
    truth = Truth(events={}, cargo_weight=config.cargo_mass * config.gravity)

    def note(events):
        for event in events:
            truth.events.setdefault(event.kind, event)
            if event.kind is not EventKind.GROUND and event.sample.tension > truth.peak_tension:
                truth.peak_tension, truth.peak_tension_time = event.sample.tension, event.t

    while sim.landing is None:
        if sim.release_time is None and release_time <= sim.t + 0.5 * step:
            before = len(sim.events)
            sim.release()
            sim.reefing_cut()
            note(sim.events[before:])
        note(sim.step(step))
        if sim.release_time is not None and sim.landing is None:
            if sim.tension > truth.peak_tension:
                truth.peak_tension, truth.peak_tension_time = sim.tension, sim.t
            sample = sim.sample()
            if sample.phase is not Phase.CARRIED and EventKind.EQUILIBRIUM not in truth.events:
                truth.theta_max = max(truth.theta_max,
                                      conversions.line_angle(sample, config.flight_path_angle))
    return truth


def message_counts(mcap_path):
    """Return ``{topic: message count}`` of an MCAP file, read with the ``mcap`` package."""
    counts = {}
    with open(mcap_path, 'rb') as stream:
        channels = {}
        for record in StreamReader(stream).records:
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                topic = channels[record.channel_id]
                counts[topic] = counts.get(topic, 0) + 1
    return counts


def rewrite_log(source, target, *, drop_topics=(), drop_metadata=(), add=(), rename=None,
                metadata=None, schemas=None, index_types=IndexType.ALL, statistics=True,
                new_topics=None):
    """
    Copy an MCAP log record by record with the ``mcap`` writer, with parts left out or changed.

    :param drop_topics: topics whose channel and messages are left out.
    :param drop_metadata: names of metadata records left out.
    :param add: ``(topic, log time in ns, CDR bytes)`` messages to append (the topic must be
        in the log or in ``new_topics``).
    :param rename: ``{old topic: new topic}``.
    :param metadata: ``{name: {key: value}}`` replacing (or adding) metadata records.
    :param schemas: ``{schema name: schema text bytes}`` replacing schema texts.
    :param index_types: the indexes to write (leave out ``IndexType.METADATA``...).
    :param statistics: write the statistics record (optional in MCAP).
    :param new_topics: ``{topic: 'pkg/msg/Type'}`` channels to add (no QoS metadata), with
        the installed schema of the type.
    :returns: ``target``, a :class:`~pathlib.Path`.
    """
    with open(source, 'rb') as stream:
        records = list(StreamReader(stream).records)  # the summary repeats schemas, channels
    header = next(r for r in records if isinstance(r, Header))
    with open(target, 'wb') as out:
        writer = Writer(out, index_types=index_types, compression=CompressionType.ZSTD,
                        use_statistics=statistics)
        writer.start(header.profile, header.library)
        schema_ids, channels, seen = {}, {}, set()
        metadata = dict(metadata or {})
        for record in records:
            if isinstance(record, Schema) and record.id not in schema_ids:
                schema_ids[record.id] = writer.register_schema(
                    record.name, record.encoding, (schemas or {}).get(record.name, record.data))
            elif isinstance(record, Channel) and record.id not in seen:
                seen.add(record.id)
                if record.topic not in drop_topics:
                    channels[record.id] = writer.register_channel(
                        (rename or {}).get(record.topic, record.topic), record.message_encoding,
                        schema_ids[record.schema_id], record.metadata)
            elif isinstance(record, Message) and record.channel_id in channels:
                writer.add_message(channels[record.channel_id], record.log_time, record.data,
                                   record.publish_time, record.sequence)
            elif isinstance(record, Metadata) and record.name not in drop_metadata:
                writer.add_metadata(record.name, metadata.pop(record.name, record.metadata))
        for name, data in metadata.items():
            writer.add_metadata(name, data)
        topics = {r.topic: channels[r.id] for r in records
                  if isinstance(r, Channel) and r.id in channels}
        for topic, type_name in (new_topics or {}).items():
            definition = message_definition(type_name)
            schema_id = writer.register_schema(definition.name, definition.encoding,
                                               definition.text.encode())
            topics[topic] = writer.register_channel(topic, 'cdr', schema_id, {})
        for topic, log_time, data in add:
            writer.add_message(topics[topic], log_time, data, log_time)
        writer.finish()
    return Path(target)


def merge_logs(sources, target):
    """
    Write the logs ``sources`` into one MCAP file, each log's topics under its own prefix.

    :param sources: ``[(mcap path, topic prefix)]``, e.g. ``[(a, '/bundle_1'), (b,
        '/bundle_2')]``: a stick's log as ``sim_node`` lays it out (each bundle's topics under
        ``bundle_<k>/``) made of single runs. The metadata records are the first log's.
    :returns: ``target``, a :class:`~pathlib.Path`.
    """
    with open(target, 'wb') as out:
        writer = Writer(out, index_types=IndexType.ALL, compression=CompressionType.ZSTD)
        started = False
        for n, (source, prefix) in enumerate(sources):
            with open(source, 'rb') as stream:
                records = list(StreamReader(stream).records)
            if not started:
                header = next(r for r in records if isinstance(r, Header))
                writer.start(header.profile, header.library)
                started = True
            schema_ids, channels = {}, {}
            for record in records:
                if isinstance(record, Schema) and record.id not in schema_ids:
                    schema_ids[record.id] = writer.register_schema(record.name, record.encoding,
                                                                   record.data)
                elif isinstance(record, Channel) and record.id not in channels:
                    channels[record.id] = writer.register_channel(
                        prefix + record.topic, record.message_encoding,
                        schema_ids[record.schema_id], record.metadata)
                elif isinstance(record, Message) and record.channel_id in channels:
                    writer.add_message(channels[record.channel_id], record.log_time,
                                       record.data, record.publish_time, record.sequence)
                elif isinstance(record, Metadata) and n == 0:
                    writer.add_metadata(record.name, record.metadata)
        writer.finish()
    return Path(target)
