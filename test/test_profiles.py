"""Scenario profiles: parsing, validation with located errors, sampling."""

import math
from pathlib import Path

import pytest

from robotics2_ros.tools.scenario_format import load_scenario, parse_scenario, ScenarioError

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def doc(**part):
    return {'scenario': {'rate_hz': 10.0, **part}}


def test_every_shipped_scenario_loads():
    files = sorted(CONFIG.glob('scenario_*.yaml'))
    assert files
    for path in files:
        scenario = load_scenario(path)
        assert scenario.duration > 0.0 and scenario.parts


def test_piecewise_constant_plus_sine_and_hold_after_the_end():
    s = parse_scenario(doc(rp={'segments': [
        {'duration': 1.0, 'effort': [1.0, 2.0]},
        {'duration': 2.0, 'effort': [0.0, -1.0],
         'sine': {'amplitude': [0.5, 0.0], 'frequency_hz': 0.25, 'phase_deg': 90.0}}]}))
    rp = s.parts['rp']
    assert rp.duration == 3.0
    assert rp.sample(0.5)['effort'] == [1.0, 2.0]
    assert rp.sample(1.0)['effort'] == pytest.approx([0.5, -1.0])  # cos(0) = 1
    assert rp.sample(2.0)['effort'] == pytest.approx([0.0, -1.0], abs=1e-12)  # cos(pi/2)
    assert rp.sample(5.0)['effort'] == pytest.approx([0.5 * math.cos(2 * math.pi), -1.0])


def test_arm_part_channels_and_settings():
    s = parse_scenario(doc(arm3r={'initial_positions': [0.1, 0.2, 0.3], 'references': True,
                                  'segments': [{'duration': 2.0, 'ee_velocity': [0.1, -0.1],
                                                'second_link_height_rate': 0.2}]}))
    arm = s.parts['arm3r']
    assert arm.initial_positions == (0.1, 0.2, 0.3) and arm.references
    assert arm.sample(1.0) == {'ee_velocity': [0.1, -0.1], 'second_link_height_rate': [0.2]}


@pytest.mark.parametrize('bad, where', [
    ({}, 'top-level key'),
    ({'scenario': {'rate_hz': 0.0, 'rp': {'segments': [{'duration': 1.0}]}}}, 'rate_hz'),
    (doc(), 'at least one'),
    (doc(rp={'segments': []}), 'non-empty list'),
    (doc(rp={'segments': [{'duration': -1.0}]}), 'rp segment 0: duration'),
    (doc(rp={'segments': [{'duration': 1.0, 'effort': [1.0]}]}), 'rp segment 0: effort'),
    (doc(rp={'segments': [{'duration': 1.0, 'effort': [1.0, float('nan')]}]}), 'finite'),
    (doc(arm3r={'segments': [{'duration': 1.0, 'ee_velocity': 'fast'}]}), 'ee_velocity'),
    (doc(rp={'segments': [{'duration': 1.0}]}, bogus=1), 'unknown key'),
])
def test_invalid_scenarios_are_refused_with_the_place_named(bad, where):
    with pytest.raises(ScenarioError, match=where):
        parse_scenario(bad, 'x.yaml')


def test_unreadable_file_is_a_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match='cannot read'):
        load_scenario(tmp_path / 'missing.yaml')


def _parsers():
    from robotics2_ros.tools import demo, record, scenario
    return {'scenario': lambda extra: scenario.parse_args(['algorithmic_singularity', *extra]),
            'demo': lambda extra: demo.parse_args(extra),
            'record': lambda extra: record.parse_arguments(['--all', *extra])}


@pytest.mark.parametrize('tool, option', [('scenario', '--duration'), ('scenario', '--rate'),
                                          ('demo', '--duration'), ('record', '--duration')])
@pytest.mark.parametrize('value', ['0', '-1', 'nan', 'inf'])
def test_non_positive_durations_and_rates_are_refused_not_defaulted(capsys, tool, option,
                                                                    value):
    with pytest.raises(SystemExit) as exit_info:
        _parsers()[tool]([option, value])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert option in err and '> 0' in err, err


@pytest.mark.parametrize('tool, option', [('scenario', '--duration'), ('scenario', '--rate'),
                                          ('demo', '--duration'), ('record', '--duration')])
def test_positive_durations_and_rates_are_kept(tool, option, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # record refuses an existing default output folder
    options = _parsers()[tool]([option, '0.5'])
    assert getattr(options, option.lstrip('-')) == 0.5
