"""
``replay``: publish a recorded run back onto its topics, with the original timing and QoS.

Messages go out as the recorded CDR bytes (``Publisher.publish(bytes)``), never deserialised;
``/clock`` follows the log. Options, timing, commands and exit status: doc/recording.md,
"replay".
"""

import argparse
import fnmatch
import importlib
import re
import signal
import sys
import time

from para2body_ros.recording.errors import RecordingError
from para2body_ros.recording.qos import CLOCK as CLOCK_QOS
from para2body_ros.recording.qos import QosProfile
from para2body_ros.recording.reader import RunLog

NODE_NAME = 'replay'
CLOCK_TOPIC = '/clock'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
COMMAND_NAMES = ('release', 'reefing_cut')
"""The last name component of ``sim_node``'s command topics (its ``COMMANDS``)."""
COMMAND_TYPE = 'std_msgs/msg/Empty'

_NS = 1_000_000_000
_MAX_SLEEP_S = 0.1  # sleep in slices so Ctrl-C and shutdown are served promptly
_ACK_TIMEOUT_S = 2.0
_LONG_WAIT_S = 10.0  # wall time to the next message beyond which replay says it is waiting


class ReplayError(RecordingError):
    """The log holds nothing to replay, or an option does not fit it."""


def combine_offers(profiles):
    """
    Return the QoS to offer on replay for the profiles recorded for one topic.

    One profile, or several equal ones: that profile. Several different ones: as rosbag2's
    player adapts them, reliable only if all were reliable, transient local only if all were,
    keep last with the largest depth. None recorded: reliable, volatile, keep last 10.

    :param profiles: a list of :class:`~para2body_ros.recording.QosProfile`.
    """
    if not profiles:
        return QosProfile()
    if all(p == profiles[0] for p in profiles):
        return profiles[0]
    reliable = all(p.reliability == 'reliable' for p in profiles)
    latched = all(p.durability == 'transient_local' for p in profiles)
    return QosProfile(
        depth=max(max(p.depth for p in profiles), 1),
        reliability='reliable' if reliable else 'best_effort',
        durability='transient_local' if latched else 'volatile')


def _normalise(name):
    return name if name.startswith('/') else '/' + name


def select_topics(topics, include=None, exclude=None):
    """
    Return the topic names that pass the filter, in sorted order.

    :param topics: the log's topic names.
    :param include: patterns (``fnmatch``; a leading ``/`` may be left out); ``None``: all.
    :param exclude: patterns to leave out.
    :raises ReplayError: if an include pattern matches no topic of the log.
    """
    selected = set(topics) if include is None else set()
    for pattern in include or ():
        matched = fnmatch.filter(topics, _normalise(pattern))
        if not matched:
            known = ', '.join(sorted(topics))
            raise ReplayError(f'--topics {pattern}: the log has no such topic (topics: {known})')
        selected.update(matched)
    for pattern in exclude or ():
        selected.difference_update(fnmatch.filter(topics, _normalise(pattern)))
    return sorted(selected)


def is_command(topic, type_name):
    """
    Return whether a recorded topic is a ``sim_node`` command (``release``, ``reefing_cut``).

    Any namespace (``/drop1/release``); only ``std_msgs/msg/Empty``, the commands' type.
    """
    return type_name == COMMAND_TYPE and topic.rsplit('/', 1)[-1] in COMMAND_NAMES


def leave_out_commands(topics, type_names):
    """
    Split selected topics into ``(to play, command topics left out)``.

    :param topics: the selected topic names.
    :param type_names: ``{topic: pkg/msg/Type}``.
    """
    commands = [t for t in topics if is_command(t, type_names[t])]
    return [t for t in topics if t not in commands], commands


def message_class(type_name):
    """
    Return the installed Python class of a message type, or ``None``.

    :param type_name: ``pkg/msg/Type``.
    """
    parts = type_name.split('/')
    if len(parts) != 3 or parts[1] != 'msg':
        return None
    try:
        module = importlib.import_module(f'{parts[0]}.msg')
    except ImportError:
        return None
    return getattr(module, parts[2], None)


class Player:
    """
    Publish a :class:`~para2body_ros.recording.reader.RunLog` from an rclpy node.

    :param node: the rclpy node to publish from.
    :param log: the open log.
    :param topics: topic names to play (a subset of ``log.topics``).
    :param rate: playback rate factor (> 0).
    :param start_offset: seconds of the log to skip.
    :param clock: publish ``/clock`` (the log's, or synthesised).
    """

    def __init__(self, node, log, topics, *, rate=1.0, start_offset=0.0, clock=True):
        from rclpy.exceptions import NameValidationException

        self.node = node
        self.log = log
        self.rate = rate
        self.start_ns = log.start_ns + round(start_offset * _NS)
        self.publishers = {}
        self.skipped = {}
        logger = node.get_logger()
        for topic in topics:
            if topic == CLOCK_TOPIC and not clock:
                continue
            info = log.topics[topic]
            cls = message_class(info.type_name)
            if cls is None:
                self.skipped[topic] = info.type_name
                logger.warning(f'{topic}: message type {info.type_name} is not installed; '
                               'topic skipped')
                continue
            qos = combine_offers(list(info.offered_qos_profiles))
            try:
                self.publishers[topic] = node.create_publisher(cls, topic, qos.to_rclpy())
            except NameValidationException as err:
                self.skipped[topic] = info.type_name
                reason = str(err).splitlines()[0].removeprefix('Invalid topic name: ')
                logger.warning(f'{topic!r} is not a valid ROS topic name ({reason}); topic '
                               'skipped (remap it with --ros-args -r)')
                continue
        self.latched = [t for t in self.publishers
                        if combine_offers(list(log.topics[t].offered_qos_profiles)).durability
                        == 'transient_local']
        self.clock_publisher = None
        self.clock_msg = None
        if clock and CLOCK_TOPIC not in log.topics:
            from rosgraph_msgs.msg import Clock
            self.clock_msg = Clock()
            self.clock_publisher = node.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS.to_rclpy())
        self.played = 0

    def _publish_clock(self, time_ns):
        stamp = self.clock_msg.clock
        stamp.sec, stamp.nanosec = divmod(time_ns, _NS)
        self.clock_publisher.publish(self.clock_msg)

    def play_once(self, ok):
        """
        Play the log once from the start offset, in real time scaled by the rate.

        :param ok: a callable returning ``False`` to stop (``rclpy.ok``).
        :returns: ``True`` if played to the end.
        """
        if self.start_ns > self.log.start_ns and self.latched:
            last = {}
            for message in self.log.messages(topics=self.latched, end_ns=self.start_ns):
                last[message.topic] = message
            for message in sorted(last.values(), key=lambda m: m.log_time_ns):
                self.publishers[message.topic].publish(message.data)
        wall0 = time.monotonic()
        clock_ns = -1
        for message in self.log.messages(topics=list(self.publishers), start_ns=self.start_ns):
            due = wall0 + (message.log_time_ns - self.start_ns) / _NS / self.rate
            told = False
            while True:
                if not ok():
                    return False
                wait = due - time.monotonic()
                if wait <= 0.0:
                    break
                if wait > _LONG_WAIT_S and not told:
                    told = True  # a gap in the log: say why nothing is published
                    self.node.get_logger().info(
                        f'next message at log time {message.log_time_ns / _NS:.3f} s, in '
                        f'{wait:.0f} s (a gap in the log; Ctrl-C stops, a higher --rate or '
                        'a --start-offset past it skips it)')
                time.sleep(min(wait, _MAX_SLEEP_S))
            if self.clock_publisher is not None and message.log_time_ns > clock_ns:
                clock_ns = message.log_time_ns
                self._publish_clock(clock_ns)
            self.publishers[message.topic].publish(message.data)
            self.played += 1
        return True

    def wait_for_acks(self, timeout=_ACK_TIMEOUT_S):
        """Wait (bounded) until reliable subscribers acknowledged what was published."""
        from rclpy.duration import Duration
        deadline = time.monotonic() + timeout
        for publisher in list(self.publishers.values()):
            remaining = max(deadline - time.monotonic(), 0.0)
            publisher.wait_for_all_acked(Duration(nanoseconds=round(remaining * _NS)))


def _positive(text):
    value = float(text)
    if not value > 0.0 or value == float('inf'):
        raise argparse.ArgumentTypeError(f'{text} is not a finite number > 0')
    return value


def _non_negative(text):
    value = float(text)
    if not value >= 0.0 or value == float('inf'):
        raise argparse.ArgumentTypeError(f'{text} is not a finite number >= 0')
    return value


def _port(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text} is not a TCP port (an integer in [0, 65535])')
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f'{text} is not a TCP port (an integer in [0, 65535])')
    return value


def build_parser():
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='replay',
        description='Publish a recorded run (a bag directory or a ROS 2 .mcap) back onto its '
                    'topics with the original timing and recorded QoS, and /clock from the '
                    'log so use_sim_time peers follow. ROS arguments go after --ros-args.')
    parser.add_argument('log', help='a bag directory (with metadata.yaml) or an .mcap file')
    parser.add_argument('-r', '--rate', type=_positive, default=1.0, metavar='FACTOR',
                        help='playback rate factor: 2 plays twice as fast (default 1)')
    parser.add_argument('-s', '--start-offset', type=_non_negative, default=0.0, metavar='S',
                        help='skip the first S seconds of the log (default 0)')
    parser.add_argument('-l', '--loop', action='store_true',
                        help='start over at the end, until interrupted')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='play only these topics (fnmatch patterns, e.g. "/cargo/*")')
    parser.add_argument('--exclude', nargs='+', metavar='TOPIC',
                        help='do not play these topics (fnmatch patterns)')
    parser.add_argument('--include-commands', action='store_true',
                        help='also play the recorded commands (the std_msgs/Empty topics '
                             'release and reefing_cut, in any namespace). By default they are '
                             'left out, so that a replay never releases or cuts in a live '
                             'system')
    parser.add_argument('--no-clock', action='store_true',
                        help="publish no /clock (by default the log's /clock messages, or a "
                             '/clock synthesised from the log times, are published whatever '
                             'the topic filter)')
    parser.add_argument('--skip-check', action='store_true',
                        help='do not read the whole log for corrupt data before playing '
                             '(by default a damaged log is refused before anything is '
                             'published)')
    parser.add_argument('--delay', type=_non_negative, default=0.0, metavar='S',
                        help='wait S seconds after creating the publishers before playing, '
                             'for discovery (default 0)')
    parser.add_argument('--wait-for-subscribers', type=_non_negative, default=0.0,
                        metavar='S', help='before playing, wait up to S seconds until every '
                                          'played topic has a subscriber (default 0: do not '
                                          'wait)')
    parser.add_argument('--foxglove-port', type=_port, metavar='PORT',
                        help='serve the log to Foxglove on a WebSocket server at this port '
                             '(e.g. 8765; 0: any free port) instead of publishing on ROS, '
                             'from the first subscription of a client: '
                             "Foxglove's playback bar plays, pauses, changes the speed and "
                             'seeks; at the end it pauses until a seek (or --loop). Ctrl-C '
                             'stops it')
    parser.add_argument('--foxglove-address', default='127.0.0.1', metavar='ADDR',
                        help='address of the Foxglove server (default 127.0.0.1, loopback; '
                             'another address exposes the log, without authentication)')
    return parser


def _split_ros_args(argv):
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        return argv[:i], argv[i:]
    return argv, []


def _error(text):
    print(f'replay: error: {text}', file=sys.stderr)
    return 1


def main(argv=None):
    """
    Run ``replay``.

    :param argv: arguments without the program name (default ``sys.argv[1:]``).
    :returns: the exit status.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    own, ros_args = _split_ros_args(argv)
    args = build_parser().parse_args(own)
    try:
        log = RunLog(args.log)
    except RecordingError as err:
        return _error(err)
    with log:
        try:
            topics = select_topics(list(log.topics), args.topics, args.exclude)
            commands = []
            if not args.include_commands:
                topics, commands = leave_out_commands(
                    topics, {t: log.topics[t].type_name for t in topics})
            if args.start_offset and log.start_ns is not None \
                    and log.start_ns + args.start_offset * _NS > log.end_ns:
                raise ReplayError(f'--start-offset {args.start_offset:g} s is past the end of '
                                  f'the log ({(log.end_ns - log.start_ns) / _NS:.3f} s)')
            if log.message_count == 0:
                raise ReplayError(f'{log.path} holds no messages: nothing to play')
            if not topics or not log.message_count:
                raise ReplayError(f'{log.path}: nothing to play (no message on the selected '
                                  'topics' + (', command topics left out without '
                                              '--include-commands' if commands else '') + ')')
            if not args.skip_check:
                log.check()
        except RecordingError as err:
            return _error(err)
        if CLOCK_TOPIC not in topics and CLOCK_TOPIC in log.topics and not args.no_clock:
            topics.append(CLOCK_TOPIC)  # the clock follows the log whatever the filter
        if args.foxglove_port is not None:
            if args.no_clock and CLOCK_TOPIC in topics:
                topics.remove(CLOCK_TOPIC)
            return _serve_foxglove(log, topics, args, commands)
        return _play(log, topics, args, ros_args, commands)


def _serve_foxglove(log, topics, args, commands=()):
    """Serve the log to Foxglove until Ctrl-C (``--foxglove-port``)."""
    from para2body_ros.ros.foxglove_player import FoxglovePlayer, FoxgloveReplayError
    # SIGINT stops it even when started with SIGINT ignored (a shell script's `replay ... &`:
    # Python then leaves KeyboardInterrupt off, and the replay would serve on after the signal).
    signal.signal(signal.SIGINT, signal.default_int_handler)

    latched = [t for t in topics if combine_offers(
        list(log.topics[t].offered_qos_profiles)).durability == 'transient_local']
    try:
        player = FoxglovePlayer(log, topics, latched=latched, host=args.foxglove_address,
                                port=args.foxglove_port, rate=args.rate,
                                start_offset=args.start_offset, loop=args.loop)
    except FoxgloveReplayError as err:
        return _error(err)
    try:
        if commands:
            print(f'replay: not serving the commands {", ".join(commands)} '
                  '(--include-commands serves them)', flush=True)
        print(f'replay: serving {log.path} to Foxglove on ws://{args.foxglove_address}:'
              f'{player.port} ({len(topics)} topics, rate {args.rate:g}'
              + (', loop' if args.loop else '') + '); it plays when a client subscribes; '
              'Ctrl-C stops', flush=True)
        player.play()
    except KeyboardInterrupt:
        pass
    finally:
        player.close()
    print(f'replay: served {player.played} messages', file=sys.stderr)
    return 0


def _play(log, topics, args, ros_args, commands=()):
    from para2body_ros.cli import params_file_refusal
    import rclpy
    from rclpy.exceptions import NameValidationException
    from rclpy.executors import ExternalShutdownException
    refusal = params_file_refusal(ros_args)
    if refusal is not None:
        print(f'replay: error: --ros-args: {refusal}', file=sys.stderr)
        return 2
    try:
        rclpy.init(args=['replay'] + ros_args)
    except Exception as err:  # noqa: BLE001 - RCLError, UnknownROSArgsError: bad --ros-args
        print(f'replay: error: --ros-args: {_rcl_reason(err)}', file=sys.stderr)
        return 2
    try:
        node = rclpy.create_node(NODE_NAME)
    except (NameValidationException, ValueError) as err:
        rclpy.try_shutdown()
        print(f'replay: error: --ros-args: {_rcl_reason(err)}', file=sys.stderr)
        return 2
    status = 0
    try:
        player = Player(node, log, topics, rate=args.rate, start_offset=args.start_offset,
                        clock=not args.no_clock)
        if not player.publishers:
            raise ReplayError('no selected topic has an installed message type: nothing to '
                              'play')
        if commands:
            node.get_logger().info(f'not playing the commands {", ".join(commands)} '
                                   '(--include-commands plays them)')
        _wait_for_subscribers(player, args.wait_for_subscribers, rclpy.ok)
        _sleep(args.delay, rclpy.ok)
        node.get_logger().info(
            f'playing {log.path} ({len(player.publishers)} topics, rate {args.rate:g}'
            + (', loop' if args.loop else '') + ')')
        while player.play_once(rclpy.ok) and args.loop:
            pass
        if rclpy.ok():
            player.wait_for_acks()
            node.get_logger().info(f'played {player.played} messages')
        else:  # stopped by a signal: the context (and /rosout) is gone
            print(f'replay: stopped after {player.played} messages', file=sys.stderr)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RecordingError as err:
        status = _error(err)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return status


def _rcl_reason(err):
    """Return the first line of an rcl error without its C source locations."""
    if type(err).__name__ == 'UnknownROSArgsError':  # its text is the list's repr
        unknown = re.findall(r"'((?:[^'\\]|\\.)*)'", str(err))
        return 'unknown ROS arguments: ' + ' '.join(unknown or [str(err)])
    text = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    text = re.sub(r', at /\S+:\d+', '', text)
    return text.removeprefix('failed to initialize rcl: ')


def _sleep(duration, ok):
    """Sleep ``duration`` s in slices, returning early on shutdown (any duration, no overflow)."""
    deadline = time.monotonic() + duration
    while ok():
        wait = deadline - time.monotonic()
        if wait <= 0.0:
            return
        time.sleep(min(wait, _MAX_SLEEP_S))


def _wait_for_subscribers(player, timeout, ok):
    if timeout <= 0.0:
        return
    deadline = time.monotonic() + timeout
    while ok() and time.monotonic() < deadline:
        if all(p.get_subscription_count() > 0 for p in player.publishers.values()):
            return
        time.sleep(0.02)
    missing = sorted(t for t, p in player.publishers.items() if p.get_subscription_count() == 0)
    if missing:
        player.node.get_logger().warning(
            f'no subscriber after {timeout:g} s on {", ".join(missing)}; playing anyway')


if __name__ == '__main__':
    sys.exit(main())
