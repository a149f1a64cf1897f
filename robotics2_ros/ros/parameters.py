"""Declarative ROS parameters: one table per node gives declaration, validation and docs.

Each node lists ``ParameterSpec`` entries.  ``declare_parameters`` declares them with a
``ParameterDescriptor`` (description with unit, range text, read-only where structural) and
installs an on-set callback that only *checks* values (type, range, choices, length,
finiteness) and returns ``SetParametersResult(successful, reason)``; applying a change is the
node's business (post-set callback).  Values loaded from YAML at start-up go through the same
check: a bad one raises ``ConfigurationError`` naming the parameter and the accepted range, so
the node exits non-zero instead of running half-configured.  The same table renders the README's
parameter tables (``markdown_table``), and a test keeps the two in step.

An integer given for a double (``-p rate_hz:=100``, ``rate_hz: 100`` in YAML, or a run-time
``ros2 param set ... 100``), or an integer array for a double array, is taken as the same
number in floating point: that is what people type, and nothing is lost.  Any other type (a
string for a list, a list for a number, a bool for a string) is refused with one message
naming the parameter, its value and the expected type.

Nothing given at start-up is ignored in silence.  A start-up name the node does not declare (a
typo such as ``metod``, ``joint_limits.a9.*`` for a joint not in ``joint_names``) stops the node
with the nearest known name, unless ``allow_unknown_parameters`` (declared on every node) is
true, which turns it into a warning; names that reach the node only through a wildcard section
(``/**:``) are refused only if no node of the suite declares them (``suite_parameters``).  A
params-file section naming no node of the suite is warned about, and refused when its nearest
suite node is this one (``task_priority_controler:``).  A parameter that must be given when
another is true (``min_position`` with ``has_position_limits``) is never taken from its default.
"""

from dataclasses import dataclass
import math
import sys
from typing import Any, Callable, Optional, Sequence

from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult)
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter

from robotics2_ros.ros.parameter_sources import command_line_sections


class ConfigurationError(RuntimeError):
    """A parameter value the node cannot run with (start-up)."""


_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
}
_ARRAY_TYPES = {
    float: ParameterType.PARAMETER_DOUBLE_ARRAY,
    str: ParameterType.PARAMETER_STRING_ARRAY,
    int: ParameterType.PARAMETER_INTEGER_ARRAY,
}


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: its default, meaning, unit and accepted values.

    Attributes:
        name: parameter name.
        default: default value; its Python type fixes the ROS type (a list: an array of
            ``item_type``).
        description: what it does, for people (``ros2 param describe``).
        unit: physical unit, '' if none.
        low, high: accepted closed range for numbers (or for every array element).
        low_open: if True the lower bound is excluded (``> low``).
        choices: accepted values for strings.
        length: required array length (None: any non-empty length).
        read_only: structural parameters that cannot change while running.
        item_type: element type of an array parameter (default from the first element).
        check_fn: extra check returning an error text or None.
        required_with: name of a bool parameter: when it is true at start-up this one must be
            given (YAML or -p), its default is never taken (a limit of 0 nobody asked for).

    """

    name: str
    default: Any
    description: str
    unit: str = ''
    low: Optional[float] = None
    high: Optional[float] = None
    low_open: bool = False
    choices: Optional[Sequence[str]] = None
    length: Optional[int] = None
    read_only: bool = False
    item_type: Optional[type] = None
    check_fn: Optional[Callable[[Any], Optional[str]]] = None
    required_with: Optional[str] = None

    @property
    def is_array(self) -> bool:
        """True for array parameters."""
        return isinstance(self.default, (list, tuple))

    @property
    def element_type(self) -> type:
        """Python type of the value (of each element for arrays)."""
        if self.is_array:
            return self.item_type or type(self.default[0])
        return type(self.default)

    @property
    def ros_type(self) -> int:
        """rcl_interfaces ParameterType of this parameter."""
        table = _ARRAY_TYPES if self.is_array else _TYPES
        return table[self.element_type]

    def accepted(self) -> str:
        """Human-readable accepted values, e.g. '> 0' or 'one of a, b'."""
        parts = []
        if self.choices:
            parts.append('one of ' + ', '.join(self.choices))
        if self.low is not None or self.high is not None:
            lo = '' if self.low is None else (
                f'> {self.low:g}' if self.low_open else f'>= {self.low:g}')
            hi = '' if self.high is None else f'<= {self.high:g}'
            bound = ' and '.join(p for p in (lo, hi) if p)
            parts.append(('each ' if self.is_array else '') + bound)
        if self.length is not None:
            parts.append(f'{self.length} entries')
        if self.required_with:
            parts.append(f'required when {self.required_with} is true')
        return '; '.join(parts) if parts else 'any'

    def descriptor(self) -> ParameterDescriptor:
        """ROS descriptor: type, description with unit, constraints text, ranges, read-only."""
        unit = f' [{self.unit}]' if self.unit else ''
        desc = ParameterDescriptor(
            name=self.name, type=self.ros_type, description=self.description + unit,
            additional_constraints=self.accepted(), read_only=self.read_only)
        closed = not self.low_open and self.low is not None and self.high is not None
        if closed and not self.is_array:
            if self.element_type is float:
                desc.floating_point_range = [FloatingPointRange(
                    from_value=float(self.low), to_value=float(self.high), step=0.0)]
            elif self.element_type is int:
                desc.integer_range = [IntegerRange(
                    from_value=int(self.low), to_value=int(self.high), step=0)]
        return desc

    def check(self, value) -> Optional[str]:
        """Return why ``value`` is not acceptable, or None if it is."""
        # A string is iterable: without this, 'tip' would pass as the task list ['t', 'i', 'p'].
        if self.is_array != isinstance(value, (list, tuple)):
            return f'{self.name} = {value!r} is not {_a(_type_name(self))}'
        values = list(value) if self.is_array else [value]
        if self.is_array and not values:
            return f'{self.name} must not be empty'
        if self.length is not None and len(values) != self.length:
            return f'{self.name} has {len(values)} entries, accepted: {self.accepted()}'
        for item in values:
            if self.element_type in (float, int) and (isinstance(item, bool) or not isinstance(
                    item, (int, float))):
                return f'{self.name} = {value!r} is not a number, expected {_type_name(self)}'
            if self.element_type is int and not isinstance(item, int):
                return f'{self.name} = {value!r} is not an integer, expected {_type_name(self)}'
            if self.element_type in (str, bool) and not isinstance(item, self.element_type):
                return f'{self.name} = {value!r} is not {_a(_type_name(self))}'
            if self.element_type in (float, int) and not math.isfinite(item):
                return f'{self.name} = {value!r} is not finite, accepted: {self.accepted()}'
            if self.choices and item not in self.choices:
                return f'{self.name} = {item!r} is not accepted: {self.accepted()}'
            if self.low is not None and (item <= self.low if self.low_open else item < self.low):
                return f'{self.name} = {value!r} is out of range, accepted: {self.accepted()}'
            if self.high is not None and item > self.high:
                return f'{self.name} = {value!r} is out of range, accepted: {self.accepted()}'
        if self.check_fn is not None:
            reason = self.check_fn(value)
            if reason:
                return f'{self.name} = {value!r}: {reason}'
        return None


#: Declared on every node by ``declare_parameters`` (and listed in every README table).
ALLOW_UNKNOWN = ParameterSpec(
    'allow_unknown_parameters', False,
    'false: a start-up parameter this node does not declare (a typo, a joint not in '
    'joint_names), or a params-file section misspelling its name, stops it (exit 2) naming '
    'the nearest known name; true: a warning only', read_only=True)


def common_specs() -> list:
    """Return the parameters every node declares besides its own table."""
    return [ALLOW_UNKNOWN]


def declare_parameters(node, specs: Sequence[ParameterSpec],
                       cross_check: Optional[Callable[[dict], Optional[str]]] = None,
                       on_change: Optional[Callable[[set], None]] = None,
                       argv: Optional[Sequence[str]] = None) -> dict:
    """Declare ``specs`` on ``node`` with validation; return a live {name: value} dict.

    The dict is updated after every accepted change, then ``on_change`` is called with the
    set of changed names, so a node reads its parameters from the dict and uses ``on_change``
    only for side effects such as a new timer period.  (rclpy calls post-set callbacks in the
    reverse order of registration, so a node's own post-set callback could run before the
    dict is updated: use ``on_change`` instead.)  ``common_specs()`` are declared too.

    Args:
        node: the rclpy node.
        specs: the node's parameter table.
        cross_check: optional check of the values taken together (after a change), returning
            an error text or None; e.g. that joint_names and link_lengths have one length.
        on_change: optional callback run after the dict is updated, with the changed names.
        argv: the command line rclpy was initialised with (default ``sys.argv``, what
            ``rclpy.init(args=None)`` reads), for where each start-up value came from.

    Raises:
        ConfigurationError: a start-up value (from YAML or --ros-args -p) is refused, or
            unknown, or a required one is missing.

    """
    specs = list(specs) + common_specs()
    by_name = {s.name: s for s in specs}
    current = {}
    declared = []  # non-empty once every parameter is declared: no on_change before that

    def on_set(params):
        proposed = dict(current)
        for param in params:
            spec = by_name.get(param.name)
            if spec is None:
                continue
            reason = spec.check(_python_value(param.value))
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            proposed[param.name] = _python_value(param.value)
        # Not while declaring: the start-up cross-check runs once, below, on every value; run
        # here, its error would be raised as the error of whichever parameter came last.
        if cross_check is not None and declared:
            reason = cross_check(proposed)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True, reason='')

    def post_set(params):
        changed = set()
        for param in params:
            if param.name in by_name:
                current[param.name] = _python_value(param.value)
                changed.add(param.name)
        if on_change is not None and changed and declared:
            on_change(changed)

    def pre_set(params):
        # rclpy checks the type before any on-set callback: convert integers for doubles here.
        return [_as_declared_type(by_name.get(p.name), p) for p in params]

    _refuse_unknown(node, by_name, start_up_value(node, ALLOW_UNKNOWN),
                    sys.argv if argv is None else argv)
    node.add_pre_set_parameters_callback(pre_set)
    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post_set)
    values = {}
    for spec in specs:
        value = start_up_value(node, spec)
        try:
            param = node.declare_parameter(spec.name, value, spec.descriptor(),
                                           ignore_override=True)
        except ParameterException as err:
            # Not expected (start_up_value checked the value): rclpy's text would name the
            # parameter a second time, and the reason is ours anyway.
            raise ConfigurationError(
                f'{spec.name} = {value!r} is refused, accepted: {spec.accepted()}') from err
        values[spec.name] = _python_value(param.value)
    current.update(values)
    missing = missing_required(specs, current, set(_overrides(node)))
    if missing:
        raise ConfigurationError(missing)
    if cross_check is not None:
        reason = cross_check(current)
        if reason:
            raise ConfigurationError(reason)
    declared.append(True)
    return current


def missing_required(specs: Sequence[ParameterSpec], values: dict, given: set) -> Optional[str]:
    """Return the error for parameters required by a true flag but not given, or None.

    Args:
        specs: the table.
        values: the start-up values (the flags are read here).
        given: the names given at start-up (YAML, -p); a default does not count.

    """
    missing = [f'{s.name} must be given: {s.required_with} is true (its default '
               f'{s.default!r} is not taken)'
               for s in specs if s.required_with and values.get(s.required_with) is True
               and s.name not in given]
    return '; '.join(missing) or None


def start_up_value(node, spec: ParameterSpec):
    """Return the checked start-up value of ``spec`` (override or default), ints as doubles.

    Raises:
        ConfigurationError: the value is refused (wrong type, out of range), naming it once.

    """
    override = _overrides(node).get(spec.name)
    if override is None:
        return _ros_default(spec)
    value = _coerce(spec, _python_value(override.value))
    reason = spec.check(value)
    if reason:
        raise ConfigurationError(reason)
    return value


def given_names(node) -> set:
    """Return the names given at start-up (params files, ``-p``); a default is not given."""
    return set(_overrides(node))


def _overrides(node) -> dict:
    # rclpy keeps the --ros-args -p and params-file values in _parameter_overrides and has no
    # public accessor for them; reading them first lets an integer become the double declared.
    return node._parameter_overrides


def _refuse_unknown(node, by_name: dict, allow: bool, argv: Sequence[str]) -> None:
    """Raise ``ConfigurationError`` for start-up names the node does not know (or warn)."""
    # suite_parameters builds on the stack tables, which import this module.
    from robotics2_ros.ros.suite_parameters import unknown_parameter_problems
    logger = node.get_logger()
    sections, unreadable = command_line_sections(argv)
    for path in unreadable:
        logger.warning(f'--params-file {path} could not be read again: its names are taken as '
                       'given to this node')
    # The parameters rclpy itself declared (use_sim_time, ...) are known.
    known = set(by_name) | set(node.list_parameters([], 0).names)
    overrides = {name: _python_value(p.value) for name, p in _overrides(node).items()}
    refused, notes = unknown_parameter_problems(
        node.get_name(), node.get_fully_qualified_name(), known, overrides, sections)
    for note in notes:
        logger.warning(note)
    if refused and not allow:
        raise ConfigurationError(
            '; '.join(refused) + ' (allow_unknown_parameters: true accepts it with a warning)')
    for problem in refused:
        logger.warning(f'{problem} (accepted: allow_unknown_parameters is true)')


def _coerce(spec: ParameterSpec, value):
    """Return ``value`` with integers made floats if ``spec`` is a double (array)."""
    if spec.element_type is not float:
        return value
    if spec.is_array and isinstance(value, list) and all(
            isinstance(v, int) and not isinstance(v, bool) for v in value):
        return [float(v) for v in value]
    if not spec.is_array and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _as_declared_type(spec: Optional[ParameterSpec], param: Parameter) -> Parameter:
    if spec is None or spec.element_type is not float:
        return param
    if param.type_ in (Parameter.Type.INTEGER, Parameter.Type.INTEGER_ARRAY):
        return Parameter(param.name, value=_coerce(spec, _python_value(param.value)))
    return param


def _ros_default(spec: ParameterSpec):
    if spec.is_array:
        return [spec.element_type(v) for v in spec.default]
    return spec.default


def _python_value(value):
    # Array parameters come back as array.array or lists; hand nodes plain lists.
    if hasattr(value, 'tolist') and not isinstance(value, (str, bytes)):
        return value.tolist()
    return list(value) if isinstance(value, (tuple,)) else value


def _a(noun: str) -> str:
    return ('an ' if noun[0] in 'aeiou' else 'a ') + noun


def _type_name(spec: ParameterSpec) -> str:
    name = spec.element_type.__name__
    name = {'float': 'double', 'str': 'string', 'int': 'integer', 'bool': 'bool'}[name]
    return f'{name} array' if spec.is_array else name


def markdown_table(specs: Sequence[ParameterSpec], common: bool = True) -> str:
    """Render specs, then ``common_specs()`` (a node's whole table), as a README table."""
    lines = ['| parameter | default | unit | accepted | meaning |', '|---|---|---|---|---|']
    for s in list(specs) + (common_specs() if common else []):
        default = list(s.default) if s.is_array else s.default
        ro = ' (read-only)' if s.read_only else ''
        lines.append(f'| `{s.name}` | `{default}` | {s.unit or "-"} | {s.accepted()} | '
                     f'{s.description}{ro} |')
    return '\n'.join(lines)
