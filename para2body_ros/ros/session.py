"""
The recording session of ``sim_node``: one rosbag2 MCAP run log per run.

:class:`RecordingSession` keeps one :class:`~para2body_ros.recording.RunRecorder` open for the
node's current run and takes every message the node publishes and every command it receives, in
the executor thread. The node serialises each message once and both publishes and records those
bytes, so the log holds exactly what went on the wire. Layout, run names, the configuration
record and fault handling: doc/recording.md, "Recording in sim_node".
"""

from dataclasses import fields
import errno
from importlib import metadata as importlib_metadata
import os
import time

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from para2body_ros.physics import AirdropConfig
from para2body_ros.recording import CONFIG_METADATA_NAME, RecordingError, RunRecorder

TIMING_KEYS = ('real_time_factor', 'publish_rate_hz', 'clock_rate_hz', 'path_interval_s',
               'auto_release_time', 'reefing_cut_delay')
"""Node parameters recorded in the configuration record besides the drop itself."""

SCENE_KEYS = ('heading', 'target_x', 'target_y', 'aircraft_start_x', 'aircraft_start_y',
              'drop_zone_latitude', 'drop_zone_longitude', 'drop_zone_elevation', 'wind_east',
              'wind_north', 'wind_profile_file', 'wind_reference_height', 'wind_shear_exponent',
              'turbulence', 'turbulence_seed', 'atmosphere', 'aircraft_track')
"""The drop's place and air in the configuration record (the wind as at the run's start)."""


def type_name(msg_type):
    """Return ``pkg/msg/Type`` of a generated ROS 2 message class."""
    package, kind = msg_type.__module__.split('.')[:2]
    return f'{package}/{kind}/{msg_type.__name__}'


def package_version():
    """Return the installed version of para2body_ros (``unknown`` when not installed)."""
    try:
        return importlib_metadata.version('para2body_ros')
    except importlib_metadata.PackageNotFoundError:
        return 'unknown'


def _text(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def config_metadata(config, values, run_name, **extra):
    """
    Return the :data:`CONFIG_METADATA_NAME` record of a run (``str`` to ``str``).

    :param config: the run's :class:`~para2body_ros.physics.AirdropConfig`.
    :param values: the node's parameter values (``case``, ``release_altitude_m``,
        ``step_size_s`` and :data:`TIMING_KEYS` are taken from it).
    :param run_name: the log's run name.
    :param extra: further keys (``run``, ``node``, ``start_time_ns``).
    """
    record = {f.name: _text(getattr(config, f.name)) for f in fields(AirdropConfig)}
    record.update(
        case=_text(values['case']),
        release_altitude_m=_text(float(values['release_altitude_m'])),
        step_size_s=_text(float(values['step_size_s'])),
        package_version=package_version(),
        run_name=run_name,
        cargo_weight_n=_text(config.cargo_mass * config.gravity),
    )
    for key in TIMING_KEYS:
        record[key] = _text(values[key])
    for key in SCENE_KEYS:
        if key in values:
            record[key] = _text(values[key])
    for key, value in extra.items():
        record[key] = _text(value)
    return record


def node_prefix(fully_qualified_name):
    """Return the run-name prefix of a node: ``/drop1/sim_node`` -> ``drop1_sim_node``."""
    return fully_qualified_name.strip('/').replace('/', '_') or 'sim_node'


def _size(n):
    return f'{n / 1e6:.2f} MB' if n >= 100_000 else f'{n / 1e3:.1f} kB'


class RecordingSession:
    """
    The node's recording: one :class:`RunRecorder` per run (see the module docstring).

    :param record_dir: the directory the run logs go to (created if missing).
    :param prefix: run-name prefix (:func:`node_prefix`).
    :param topics: ``{key: (resolved topic name, message class, rclpy QoSProfile)}``; ``key`` is
        what :meth:`write` is called with.
    :param logger: the node's rclpy logger.
    :param recorder_options: passed to every :class:`RunRecorder` (chunking, queue limit).
    :raises RecordingError: if ``record_dir`` is empty.
    """

    def __init__(self, record_dir, prefix, topics, logger, **recorder_options):
        """Prepare the topic table; no file is opened before :meth:`start`."""
        if not str(record_dir):
            raise RecordingError('record_dir is empty: give a directory (or set record false)')
        self.record_dir = os.fspath(record_dir)
        self._prefix = prefix
        self._session = time.strftime('%Y%m%d_%H%M%S', time.gmtime())
        self._topics = {key: (name, type_name(msg_type), qos)
                        for key, (name, msg_type, qos) in topics.items()}
        self._names = {key: name for key, (name, _, _) in self._topics.items()}
        self._logger = logger
        self._options = recorder_options
        self._recorder = None
        self._run = 0
        self._handed = 0
        self._skipped = 0
        self._fault = None
        self._fault_logged = False
        self._faults = 0

    # Properties.

    @property
    def recorder(self):
        """Return the current run's :class:`RunRecorder` (``None`` before start or on a fault)."""
        return self._recorder

    @property
    def bag_dir(self):
        """Return the bag directory of the current run, or ``None``."""
        return None if self._recorder is None else self._recorder.bag_dir

    @property
    def handed(self):
        """Messages the node handed to the current run's log (published and received)."""
        return self._handed

    @property
    def faults(self):
        """Return the number of runs whose recording failed in this session."""
        return self._faults

    @property
    def fault(self):
        """Return the current run's recording fault, a :class:`RecordingError` or ``None``."""
        if self._fault is None and self._recorder is not None:
            self._fault = self._recorder.fault
        return self._fault

    # Runs.

    def probe(self):
        """
        Check now that ``record_dir`` can take run logs (created if missing).

        For a node whose first run starts later (``clock_mode: follow``): an unusable
        directory still stops it at start-up.

        :raises RecordingError: naming the directory and the reason.
        """
        try:
            os.makedirs(self.record_dir, exist_ok=True)
            if not os.access(self.record_dir, os.W_OK | os.X_OK):
                raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))
        except OSError as err:
            raise RecordingError(
                f"cannot record into '{self.record_dir}': {err.strerror or err}") from None

    def run_name(self, run):
        """Return the run name for run number ``run`` (before any collision suffix)."""
        return f'{self._prefix}_{self._session}_{run:04d}'

    def start(self, run, make_metadata, strict=False):
        """
        Close the current log and open the log of run ``run``.

        :param make_metadata: ``callable(run_name)`` returning the configuration record.
        :param strict: raise instead of recording the fault (the node's first run).
        :raises RecordingError: with ``strict``, if the log cannot be created.
        :returns: the bag directory, or ``None`` on a fault.
        """
        self.close()
        self._run = run
        self._handed = 0
        self._skipped = 0
        self._fault = None
        self._fault_logged = False
        base = self.run_name(run)
        name = base
        for attempt in range(2, 100):
            if not os.path.lexists(os.path.join(self.record_dir, name)):
                break
            name = f'{base}-{attempt}'
        recorder = None
        try:
            recorder = RunRecorder(self.record_dir, name, **self._options)
            for resolved, type_name_, qos in self._topics.values():
                recorder.add_topic(resolved, type_name_, qos)
            recorder.add_metadata(CONFIG_METADATA_NAME, make_metadata(name))
        except RecordingError as err:
            if recorder is not None:
                recorder.close()
            if strict:
                raise
            self._fault = err
            self._faults += 1
            self._fault_logged = True
            self._logger.error(f'run {run}: not recorded: {err}')
            return None
        self._recorder = recorder
        self._logger.info(f'run {run}: recording to {recorder.mcap_path}')
        return recorder.bag_dir

    @property
    def active(self):
        """Whether the current run is being recorded (a log is open and has no fault)."""
        recorder = self._recorder
        return recorder is not None and self._fault is None and recorder.fault is None

    def write(self, key, data, time_ns):
        """
        Queue one serialised message on ``key``'s topic at sim time ``time_ns``.

        :param data: the CDR bytes, or ``None`` for a message that was not serialised because
            the log is not :attr:`active` (it is counted as dropped).
        """
        recorder = self._recorder
        if recorder is None:
            if self._fault is not None:
                self._handed += 1  # the run's log could not be created
            return
        self._handed += 1
        if data is None or self._fault is not None or recorder.fault is not None:
            self._skipped += 1
            if not self._fault_logged and recorder.fault is not None:
                self._log_fault()
            return
        recorder.write(self._names[key], data, time_ns)

    def check(self):
        """Log a fault of the background writer once (call periodically, executor thread)."""
        if not self._fault_logged and self.fault is not None:
            self._log_fault()

    def _log_fault(self, fault=None):
        self._fault = fault or self._recorder.fault
        self._fault_logged = True
        self._faults += 1
        self._logger.error(f'run {self._run}: recording failed, the simulation goes on: '
                           f'{self._fault}')

    def dropped(self):
        """Messages of the current run that are not in its log (refused or lost on a fault)."""
        recorder = self._recorder
        if recorder is None:
            return self._handed
        stats = recorder.stats()
        if self.fault is not None:
            return self._handed - stats.durable
        return stats.dropped + self._skipped

    def close(self):
        """
        Finish the current log (idempotent) and log what it holds.

        :returns: ``True`` if there was no log or it was finished without fault.
        """
        recorder = self._recorder
        if recorder is None:
            return self._fault is None
        self._recorder = None
        clean = recorder.close()
        stats = recorder.stats()
        kept = stats.written if clean else (
            recorder.summary.message_count if recorder.summary is not None else stats.durable)
        where = recorder.bag_dir
        if clean and kept == self._handed:
            self._logger.info(f'run {self._run}: log closed: {where} ({kept} messages, '
                              f'{_size(stats.size_bytes)}, {stats.chunks} chunks)')
        else:
            fault = recorder.fault
            if fault is not None and not self._fault_logged:
                self._log_fault(fault)
            self._logger.error(
                f'run {self._run}: log closed: {where} holds {kept} of {self._handed} messages'
                + (f' ({fault})' if fault is not None else ''))
        return clean and kept == self._handed

    # Diagnostics.

    def status(self, node_name):
        """Return the ``DiagnosticStatus`` of the recording (ERROR with the reason on a fault)."""
        status = DiagnosticStatus(name=f'{node_name}: recording', hardware_id='para2body_ros')
        recorder = self._recorder
        fault = self.fault
        values = {'run': self._run, 'record_dir': self.record_dir,
                  'log': '' if recorder is None else str(recorder.mcap_path),
                  'messages': self._handed, 'dropped': self.dropped()}
        if recorder is not None:
            stats = recorder.stats()
            values.update(on_disk=stats.durable, bytes=stats.size_bytes, chunks=stats.chunks)
        if fault is not None:
            status.level = DiagnosticStatus.ERROR
            status.message = (f'recording failed: {fault}; {values["dropped"]} messages '
                              'dropped; the simulation goes on')
        else:
            status.level = DiagnosticStatus.OK
            status.message = f'recording to {values["log"]}'
        values['fault'] = '' if fault is None else str(fault)
        status.values = [KeyValue(key=key, value=str(value)) for key, value in values.items()]
        return status


def off_status(node_name):
    """Return the ``DiagnosticStatus`` of a node that does not record."""
    return DiagnosticStatus(name=f'{node_name}: recording', hardware_id='para2body_ros',
                            level=DiagnosticStatus.OK, message='off (record: false)',
                            values=[KeyValue(key='record', value='false')])
