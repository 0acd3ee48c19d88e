"""The shared command-line parser and argument types (para2body_ros.cli)."""

import argparse
import subprocess
import sys

from para2body_ros import cli
import pytest


def test_parser_errors_are_one_line_exit_2(capsys):
    parser = cli.Parser(prog='tool')
    parser.add_argument('--dt', type=cli.step_size)
    with pytest.raises(SystemExit) as stop:
        parser.parse_args(['--dt', '-1'])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err == "tool: error: argument --dt: '-1' is out of range: accepted (0, inf) s\n"
    with pytest.raises(SystemExit):
        parser.error('two\nlines')
    assert capsys.readouterr().err == 'tool: error: two lines\n'


@pytest.mark.parametrize('kind, text, message', [
    (cli.step_size, 'abc', "'abc' is not a number: accepted (0, inf) s"),
    (cli.step_size, 'inf', "'inf' is out of range: accepted (0, inf) s"),
    (cli.step_size, '0', "'0' is out of range"),
    (cli.positive_float(), 'nan', "'nan' is out of range: accepted (0, inf)"),
    (cli.positive_int, '0', "'0' is out of range: accepted 1 or more"),
    (cli.positive_int, '1.5', "'1.5' is not an integer"),
    (cli.worker_count, '-1', "'-1' is out of range: accepted 0 (one per CPU) to"),
    (cli.worker_count, '9' * 400, 'characters) is out of range: accepted 0'),
    (cli.integer_in(1, 58), '59', "'59' is out of range: accepted 1 to 58"),
    (cli.bounds, '8:4', "'8:4': accepted 0 < LOW < HIGH"),
    (cli.bounds, '1:5:1', "'1:5:1' is not LOW:HIGH"),
    (lambda t: cli.bounds(t, with_step=True), '1:5:0', 'step 0 is out of range: accepted > 0'),
])
def test_types_name_the_value_and_the_accepted_range(kind, text, message):
    with pytest.raises(argparse.ArgumentTypeError) as error:
        kind(text)
    assert message in str(error.value)
    assert len(str(error.value)) < 200


def test_types_accept_what_they_promise():
    assert cli.step_size('0.001') == 0.001
    assert cli.worker_count('0') == 0 and cli.worker_count(str(cli.max_workers())) > 0
    assert cli.bounds('1:30') == [1.0, 30.0]
    assert cli.bounds('40:220:10', with_step=True) == [40.0, 220.0, 10.0]


def test_inclusive_range():
    assert cli.inclusive_range(0.3, 0.9, 0.3, 10) == [0.3, 0.6, 0.9]
    assert cli.inclusive_range(1.0, 2.0, 0.3, 10) == [1.0, 1.3, 1.6, 1.9]
    assert len(cli.inclusive_range(1.0, 2.0, 1e-5, 100_001)) == 100_001
    too_many = '100001 values (step 1e-05): accepted at most 100000'
    for args, message in (((1.0, 2.0, 1e-5, 100_000), too_many),
                          ((1.0, 2.0, 5e-324, 10), 'inf values'),
                          ((1.0, 2.0, 0.0, 10), 'step 0 is out of range: accepted > 0'),
                          ((2.0, 1.0, 1.0, 10), 'stop 1 is below start 2'),
                          ((1e6, 1e6 + 1, 1e-6, 10**7), 'below the 12 significant digits')):
        with pytest.raises(ValueError, match=message.replace('(', r'\(').replace(')', r'\)')):
            cli.inclusive_range(*args)


def test_check_steps_refuses_runs_that_cannot_finish():
    cli.check_steps(1e-4, 300.0)  # 3e6 steps: the finest accepted at the default t_end
    cli.check_steps(1e-5, 30.0)
    with pytest.raises(ValueError, match=r'--dt 1e-07 s makes 3e\+09 steps to t_end 300 s'):
        cli.check_steps(1e-7, 300.0)
    with pytest.raises(ValueError, match='makes inf steps'):
        cli.check_steps(5e-324, 300.0)
    with pytest.raises(ValueError, match=r'1000000 configurations x 300000 steps'):
        cli.check_steps(1e-3, 300.0, 10**6)
    with pytest.raises(ValueError, match=r'--dt 400 s is longer than --t-end 300 s'):
        cli.check_steps(400.0, 300.0, t_end_name='--t-end')


def test_cli_imports_no_ros_and_no_numpy():
    code = ('import sys; import para2body_ros.cli; '
            'assert not {"rclpy", "numpy", "yaml"} & set(sys.modules), sorted(sys.modules)')
    subprocess.run([sys.executable, '-c', code], check=True, timeout=120)
