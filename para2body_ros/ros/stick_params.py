"""
A stick's parameters in ``sim_node`` and ``carp_release``, checked, and what they give.

``bundles``, ``exit_interval_s``, ``bundle_cases`` (:data:`.parameters.STICK_PARAMS`) alone and
together; each bundle's configuration, the exit intervals, ``carp_release``'s plan and the
landing it reports. doc/sim_node.md, "A stick of bundles".
"""

import dataclasses

from para2body_ros.physics import stick, table1


def stick_reason(bundles, intervals, cases):
    """
    Return why ``bundles``, ``exit_interval_s`` and ``bundle_cases`` do not go together, or None.

    One line naming the value and what is accepted: 1 or K - 1 intervals, no case or K.
    """
    if len(intervals) not in (1, bundles - 1):
        return (f'exit_interval_s = {list(intervals)!r} s is refused with bundles = {bundles}: '
                f'accepted 1 interval or {bundles - 1} (one per pair of bundles)')
    if cases and len(cases) != bundles:
        return (f'bundle_cases = {list(cases)!r} is refused with bundles = {bundles}: accepted '
                f'[] or {bundles} cases (one per bundle)')
    return None


def intervals(bundles, values):
    """Return the K - 1 exit intervals of ``exit_interval_s`` (one for all, or one per pair)."""
    values = list(values)
    return values * (bundles - 1) if len(values) == 1 else values


def bundle_configs(config, bundles, cases):
    """
    Return the stick's configurations: ``config`` for every bundle, or one per case.

    A bundle of ``bundle_cases`` flies its Table I case with ``config``'s reefing stages and
    momentum form. :raises InvalidConfigError: for a case of another aircraft speed or
    flight-path angle (:func:`~para2body_ros.physics.stick.bundle_configs`).
    """
    if not cases:
        return [config] * bundles
    configs = [dataclasses.replace(table1.case(int(n)), reefing_stages=config.reefing_stages,
                                   momentum_form=config.momentum_form) for n in cases]
    return stick.bundle_configs(configs, bundles)


def check(values):
    """Refuse ``carp_release``'s ``bundles`` and ``exit_interval_s`` that do not go together."""
    from para2body_ros.ros.parameters import ParameterConfigError
    reason = stick_reason(values['bundles'], values['exit_interval_s'], [])
    if reason is not None:
        raise ParameterConfigError(reason)


def plan(values, config, wind, altitude, cancelled):
    """
    Return ``carp_release``'s plan at ``altitude``: one drop's CARP, or a stick's green light.

    :param values: the node's parameter values (heading, target, cut delay, planning step,
        ``aircraft_track``, ``bundles``, ``exit_interval_s``: one drop and a stick are planned
        on the same run-in); ``cancelled``: a drop's planning is given up when it
        returns true (a stick's is one batch, quick).
    """
    from para2body_ros.physics.carp import compute_carp
    kwargs = {'altitude': altitude, 'heading': values['heading'],
              'target': (values['target_x'], values['target_y']),
              'cut_delay': values['reefing_cut_delay'], 'dt': values['planning_step_s'],
              'aircraft_track': values['aircraft_track']}
    if values['bundles'] == 1:
        return compute_carp(config, wind, cancelled=cancelled, **kwargs)
    return stick.compute_stick_carp(config, wind, exit_intervals=intervals(
        values['bundles'], values['exit_interval_s']), **kwargs)[0]


def landing(kind, fields, bundles):
    """
    Return the landing ``carp_release`` reports for a ``sim_node`` event, or ``None``.

    One drop's ``ground`` event (its ``landing_x_m``, ``landing_y_m``); for a stick the
    ``stick_landed`` event's centre (a stick's ``ground`` events are its first bundle's).
    """
    if bundles == 1:
        return fields if kind == 'ground' and fields.get('landing_x_m') is not None else None
    if kind != 'stick_landed' or fields.get('stick_centre_x_m') is None:
        return None
    return {'landing_x_m': fields['stick_centre_x_m'],
            'landing_y_m': fields.get('stick_centre_y_m')}
