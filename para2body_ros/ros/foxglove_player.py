"""
``replay --foxglove-port``: a run log served to Foxglove live, with its playback controls.

:class:`FoxglovePlayer` serves the selected topics of a :class:`~para2body_ros.recording.reader.
RunLog` over a Foxglove WebSocket server (the SDK's, as ``sim_node``'s live server), each on a
channel named like the topic with message encoding ``cdr`` and the schema recorded in the log,
carrying the recorded bytes at their log times, paced in wall time by the rate. The server
advertises the log's time range, so Foxglove shows its playback bar: play, pause, speed and
seeking come back as playback control requests and are applied at once (a seek resends the
last message of each latched topic before the new time, as a late subscriber would get it).
At the end the player pauses (Foxglove shows the end; a seek plays again) unless it loops. No
ROS is involved: a pip user without any ROS peer can watch a log. Playing starts when the first
client subscribes. doc/foxglove.md, "Replay a log to Foxglove".
"""

import threading
import time

import foxglove
from foxglove import Schema
from foxglove.websocket import (
    PlaybackCommand,
    PlaybackState,
    PlaybackStatus,
    ServerListener,
)
from para2body_ros.errors import Para2BodyError

TIME_PERIOD_S = 0.01
"""Shortest wall time between two time messages (they share a client's control queue)."""

SLICE_S = 0.05
"""Longest sleep: requests and Ctrl-C are served at least this often."""


class FoxgloveReplayError(Para2BodyError):
    """The replay's Foxglove server cannot start."""


class _Listener(ServerListener):
    def __init__(self, player):
        self._player = player

    def on_subscribe(self, client, channel):
        """Start playing at the first subscription."""
        self._player.started.set()

    def on_playback_control_request(self, playback_control_request):
        """Apply a play, pause, speed or seek request; return the resulting state."""
        return self._player.control(playback_control_request)


class FoxglovePlayer:
    """
    Serve a log to Foxglove (see the module docstring).

    :param log: the open :class:`~para2body_ros.recording.reader.RunLog`.
    :param topics: the topics to serve (of ``log.topics``).
    :param latched: the transient-local topics among them.
    :param host: the address to bind to.
    :param port: the TCP port (0: any free one, see :attr:`port`).
    :param rate: the playback speed, a factor of real time.
    :param start_offset: seconds of the log to skip.
    :param loop: start over at the end.
    :raises FoxgloveReplayError: if the server cannot start, naming the address and port.
    """

    def __init__(self, log, topics, *, latched=(), host='127.0.0.1', port=8765, rate=1.0,
                 start_offset=0.0, loop=False):
        self.log = log
        self.topics = list(topics)
        self.latched = [t for t in latched if t in self.topics]
        self.loop = loop
        self.start_ns = log.start_ns
        self.end_ns = log.end_ns
        self._context = foxglove.Context()
        self._log = {}
        for topic in self.topics:
            schema = log.schemas[log.topics[topic].type_name]
            channel = foxglove.Channel(topic, message_encoding='cdr', context=self._context,
                                       schema=Schema(name=schema.name, encoding=schema.encoding,
                                                     data=schema.data))
            self._log[topic] = channel.base.log
        self._lock = threading.Lock()
        self._speed = float(rate)
        self._paused = False
        self._seek_ns = min(self.start_ns + round(start_offset * 1e9), self.end_ns)
        self._current_ns = self._seek_ns
        self._changed = threading.Event()
        self.started = threading.Event()
        """Set when a client first subscribes (or sends a playback request): playing starts."""
        self.played = 0
        try:
            self.server = foxglove.start_server(
                name=f'para2body_ros replay {log.path.name}', host=host, port=port,
                context=self._context, capabilities=[foxglove.Capability.Time],
                playback_time_range=(self.start_ns, self.end_ns),
                server_listener=_Listener(self))
        except (RuntimeError, OSError, ValueError) as exc:
            reason = str(exc).removeprefix('FoxgloveError: ')
            raise FoxgloveReplayError(f'cannot start the Foxglove server on {host}:{port}: '
                                      f'{reason} (choose another --foxglove-port)') from None
        self.port = self.server.port

    # Requests (SDK threads).

    def control(self, request):
        """Apply a playback control request; return the :class:`PlaybackState` after it."""
        with self._lock:
            if request.playback_speed > 0.0:
                self._speed = float(request.playback_speed)
            self._paused = request.playback_command == PlaybackCommand.Pause
            did_seek = request.seek_time is not None
            if did_seek:
                self._seek_ns = min(max(int(request.seek_time), self.start_ns), self.end_ns)
                self._current_ns = self._seek_ns
            state = self._state(request.request_id, did_seek)
        self.started.set()
        self._changed.set()
        return state

    def _state(self, request_id=None, did_seek=False, ended=False):
        if ended:
            status = PlaybackStatus.Ended
        else:
            status = PlaybackStatus.Paused if self._paused else PlaybackStatus.Playing
        return PlaybackState(status=status, current_time=self._current_ns,
                             playback_speed=self._speed, did_seek=did_seek,
                             request_id=request_id)

    # Playing (main thread).

    def play(self, ok=lambda: True):
        """
        Serve the log until ``ok()`` is false (Ctrl-C raises ``KeyboardInterrupt`` here).

        Playing starts when a client first subscribes (:attr:`started`).

        :returns: the number of messages served.
        """
        while ok() and not self.started.wait(SLICE_S):
            pass
        while ok():
            with self._lock:
                start, self._seek_ns = self._seek_ns, None
            if start is None:  # at the end: wait for a seek
                self._changed.wait(SLICE_S)
                self._changed.clear()
                continue
            if self._play_from(start, ok) and ok():
                if self.loop:
                    with self._lock:
                        self._seek_ns = self.start_ns
                    continue
                with self._lock:
                    self._paused = True
                    self._current_ns = self.end_ns
                    state = self._state(ended=True)
                # Outside the lock: an SDK thread in control() waits for it while it may hold
                # what the broadcast needs.
                self.server.broadcast_playback_state(state)
        return self.played

    def _resend_latched(self, start_ns):
        if not self.latched or start_ns <= self.start_ns:
            return
        last = {}
        for message in self.log.messages(topics=self.latched, end_ns=start_ns):
            last[message.topic] = message
        for message in sorted(last.values(), key=lambda m: m.log_time_ns):
            self._log[message.topic](message.data, message.log_time_ns, None)

    def _play_from(self, start_ns, ok):
        """Serve from ``start_ns``; return ``True`` at the end, ``False`` on a seek or stop."""
        self._resend_latched(start_ns)
        anchor_wall, anchor_ns = time.monotonic(), start_ns
        speed = self._speed
        next_time = 0.0
        for message in self.log.messages(topics=self.topics, start_ns=start_ns):
            t = message.log_time_ns
            while True:
                if not ok() or self._seek_ns is not None:
                    return False
                with self._lock:
                    paused, current_speed = self._paused, self._speed
                if paused or current_speed != speed:
                    # Re-anchor: resume (or the new speed) from the current log time.
                    anchor_wall, anchor_ns = time.monotonic(), self._current_ns
                    speed = current_speed
                    if paused:
                        self._changed.wait(SLICE_S)
                        self._changed.clear()
                        continue
                wait = anchor_wall + (t - anchor_ns) / 1e9 / speed - time.monotonic()
                if wait <= 0.0:
                    break
                self._changed.wait(min(wait, SLICE_S))
                self._changed.clear()
            self._log[message.topic](message.data, t, None)
            self.played += 1
            self._current_ns = t
            now = time.monotonic()
            if now >= next_time:
                next_time = now + TIME_PERIOD_S
                self.server.broadcast_time(t)
        self.server.broadcast_time(self._current_ns)
        return True

    def close(self):
        """Stop the server."""
        self.server.stop()
