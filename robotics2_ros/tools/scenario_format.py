"""Scenario profiles: piecewise (constant + sine) command signals read from YAML.

A scenario file (``config/scenario_*.yaml``) looks like::

    scenario:
      name: algorithmic_singularity
      description: text for people
      rate_hz: 50.0                         # publishing rate [Hz]
      arm3r:                                # optional: desired velocities of the 3R arm
        initial_positions: [0.233, 0.307, 1.387]   # rad, absolute link angles (the exercise's):
                                            # where the demo resets the arm
        references: true                    # also publish integrated position references
        segments:
          - duration: 4.0                   # s
            ee_velocity: [-0.171, 0.0]      # m/s, base frame
            second_link_height_rate: 0.098  # m/s
      rp:                                   # optional: efforts of the RP arm
        segments:
          - duration: 6.0
            effort: [0.0, 0.0]              # [tau1 N m, f2 N]
            sine: {amplitude: [0.6, 0.0], frequency_hz: 0.25}
      rp_hybrid:                            # optional: references of rp_hybrid_controller
        segments:
          - duration: 3.0
            line_velocity: 0.15             # m/s, desired ydot along the line
            contact_force: -5.0             # N, desired lambda (pressing is < 0)

Each channel is offset + amplitude sin(2 pi f (t - t_segment_start) + phase), with
``sine: {amplitude, frequency_hz, phase_deg}`` (amplitude per channel as a mapping when the part
has several channels).  Past the last
segment the signal holds the last segment's value (so a longer run keeps going) unless the
caller stops at ``duration``.  Errors name the file, the part and the segment.
"""

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Optional, Sequence

import yaml

PARTS = {
    'arm3r': {'ee_velocity': 2, 'second_link_height_rate': 1},
    'rp': {'effort': 2},
    'rp_hybrid': {'line_velocity': 1, 'contact_force': 1},
}


@dataclass(frozen=True)
class Segment:
    """One piece of a profile: per channel, offset and sine amplitude, for ``duration`` s."""

    duration: float
    offsets: dict
    amplitudes: dict
    frequency_hz: float = 0.0
    phase_deg: float = 0.0

    def value(self, channel: str, t_local: float) -> list:
        """Channel value at ``t_local`` seconds after the segment start."""
        wave = math.sin(2.0 * math.pi * self.frequency_hz * t_local
                        + math.radians(self.phase_deg))
        return [o + a * wave for o, a in zip(self.offsets[channel], self.amplitudes[channel])]


@dataclass(frozen=True)
class PartProfile:
    """The segments of one part (arm3r or rp) and its extra settings."""

    part: str
    segments: tuple
    initial_positions: Optional[tuple] = None
    references: bool = False

    @property
    def duration(self) -> float:
        """Total duration [s]."""
        return sum(s.duration for s in self.segments)

    def sample(self, t: float) -> dict:
        """Channel values at time ``t`` [s] since the profile start (held past the end)."""
        start = 0.0
        for seg in self.segments:
            if t < start + seg.duration:
                return {c: seg.value(c, t - start) for c in PARTS[self.part]}
            start += seg.duration
        last = self.segments[-1]
        return {c: last.value(c, t - (start - last.duration)) for c in PARTS[self.part]}


@dataclass(frozen=True)
class Scenario:
    """A whole scenario file."""

    name: str
    description: str
    rate_hz: float
    parts: dict
    path: str = ''

    @property
    def duration(self) -> float:
        """Longest part duration [s]."""
        return max(p.duration for p in self.parts.values())


class ScenarioError(ValueError):
    """A scenario file that cannot be used (the message says where)."""


def load_scenario(path) -> Scenario:
    """Read and validate a scenario YAML file."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ScenarioError(f'{path}: cannot read: {err}') from err
    return parse_scenario(doc, str(path))


def parse_scenario(doc, where: str = '<scenario>') -> Scenario:
    """Validate a scenario document (the dict under the top-level ``scenario`` key)."""
    if not isinstance(doc, dict) or not isinstance(doc.get('scenario'), dict):
        raise ScenarioError(f'{where}: top-level key "scenario" with a mapping is required')
    body = doc['scenario']
    rate = _number(body.get('rate_hz', 50.0), f'{where}: rate_hz')
    if not 0.0 < rate <= 10000.0:
        raise ScenarioError(f'{where}: rate_hz = {rate} must be in (0, 10000]')
    parts = {}
    for part in PARTS:
        if part in body:
            parts[part] = _parse_part(part, body[part], f'{where}: {part}')
    unknown = set(body) - set(PARTS) - {'name', 'description', 'rate_hz'}
    if unknown:
        raise ScenarioError(f'{where}: unknown key(s) {sorted(unknown)}')
    if not parts:
        raise ScenarioError(f'{where}: needs at least one of {", ".join(PARTS)}')
    return Scenario(str(body.get('name', Path(where).stem)), str(body.get('description', '')),
                    rate, parts, where)


def _parse_part(part, body, where) -> PartProfile:
    if not isinstance(body, dict) or not isinstance(body.get('segments'), list) or not body[
            'segments']:
        raise ScenarioError(f'{where}: a non-empty list "segments" is required')
    segments = []
    for k, seg in enumerate(body['segments']):
        here = f'{where} segment {k}'
        if not isinstance(seg, dict):
            raise ScenarioError(f'{here}: must be a mapping')
        duration = _number(seg.get('duration'), f'{here}: duration')
        if duration <= 0.0:
            raise ScenarioError(f'{here}: duration = {duration} must be > 0 s')
        offsets, amplitudes = {}, {}
        sine = seg.get('sine', {}) or {}
        for channel, size in PARTS[part].items():
            offsets[channel] = _vector(seg.get(channel, [0.0] * size), size, f'{here}: {channel}')
            amp = sine.get('amplitude', {}) if isinstance(sine, dict) else {}
            amp = amp.get(channel, [0.0] * size) if isinstance(amp, dict) else amp
            amplitudes[channel] = _vector(amp, size, f'{here}: sine amplitude of {channel}')
        freq = _number(sine.get('frequency_hz', 0.0), f'{here}: sine frequency_hz')
        phase = _number(sine.get('phase_deg', 0.0), f'{here}: sine phase_deg')
        segments.append(Segment(duration, offsets, amplitudes, freq, phase))
    initial = body.get('initial_positions')
    if initial is not None:
        initial = tuple(_vector(initial, len(initial), f'{where}: initial_positions'))
    return PartProfile(part, tuple(segments), initial, bool(body.get('references', False)))


def _number(value, where) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value):
        raise ScenarioError(f'{where} = {value!r} must be a finite number')
    return float(value)


def _vector(value, size, where) -> list:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, Sequence) or len(value) != size:
        raise ScenarioError(f'{where} = {value!r} must be a list of {size} numbers')
    return [_number(v, where) for v in value]
