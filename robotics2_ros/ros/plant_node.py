"""What the constrained simulators share as nodes: ticks, /clock, pause, reset, faults, status.

``FixedStepPlant`` is the ``rclpy`` node of a plant integrated in fixed steps
(``robotics2_ros.ros.plant_timing.PlantClock``): a steady-clock timer at ``publish_rate_hz``
samples the effort command (zero once older than ``command_timeout``; a stall of this process
does not age it), integrates the steps owed and publishes ``/clock`` (``publish_clock``) and
the state; ``~/pause`` (std_srvs/SetBool) and ``~/reset`` (std_srvs/Trigger); a fault (a step
that fails) stops integrating and publishing the state, with one ERROR log and ERROR on
``/diagnostics`` until ``~/reset``.  ``rp_simulator`` and ``constrained_arm_simulator`` are its
subclasses: they own the model, the effort's parsing and what is published.

A subclass calls ``start_plant`` once its parameters are declared, sets ``zero_effort`` (the
effort applied without a fresh command), and implements:

* ``integrate(count)``: integrate ``count`` steps under ``self.applied``; return how many it
  did (fewer: it called ``enter_fault``);
* ``constraint_values()``: the numbers of ``constraint_state`` at the state (ArithmeticError
  or ValueError: not computable), and ``state_values()``: the state's numbers; both must be
  finite, or the plant enters the fault instead of publishing;
* ``publish_state(values)``: publish the state and those values, at each tick while not
  faulted (``last_values`` holds them for ``/diagnostics``);
* ``reset_state()``: go back to the initial state, or raise ValueError (refused, nothing
  changed); return the text of the reset;
* ``diagnostic_values()`` and ``diagnostic_settings()``: key-values for ``/diagnostics``.

``plant_ready()`` (default True) tells whether there is a plant yet (a URDF from a topic).
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMessage
from std_srvs.srv import SetBool, Trigger

from robotics2_ros.ros.conversions import diagnostic_status
from robotics2_ros.ros.parameters import ParameterSpec
from robotics2_ros.ros.plant_timing import PlantClock
from robotics2_ros.ros.runtime import create_publisher, ThrottledLog

#: Rate of the periodic /diagnostics report [Hz] (faults are reported at once as well).
DIAGNOSTICS_RATE_HZ = 1.0


def plant_timing_specs() -> list:
    """Return the timing parameters: rate, real-time factor, command timeout, clock, pause."""
    return [
        ParameterSpec('publish_rate_hz', 100.0,
                      'rate of the integration ticks and of joint_states/constraint_state '
                      '(wall)', unit='Hz', low=1.0, high=1000.0),
        ParameterSpec('real_time_factor', 1.0,
                      'simulated seconds per wall second; 0 = as fast as possible', low=0.0,
                      high=100.0),
        ParameterSpec('command_timeout', 0.1,
                      'an effort command older than this (by receipt time) counts as zero; a '
                      'tick later than this is a stall of this process: one period integrated, '
                      'the rest dropped as lag, and the effort does not age by it',
                      unit='s', low=0.0, low_open=True, high=10.0),
        ParameterSpec('publish_clock', False,
                      'publish the simulated time on /clock and stamp joint_states with it',
                      read_only=True),
        ParameterSpec('start_paused', False,
                      'start paused (the initial state held and published) until ~/pause '
                      'false: a controller can take over an arm under gravity before it moves',
                      read_only=True),
    ]


class FixedStepPlant(Node):
    """A plant integrated in fixed steps on a steady-clock timer (see the module docstring)."""

    #: The ERROR text of ``/diagnostics`` before the fault's reason.
    FAULT_TEXT = 'integration stopped (~/reset)'
    #: What a reset's answer adds when it cleared a fault.
    FAULT_CLEARED = ', fault cleared'

    def start_plant(self, params: dict, dt: float, zero_effort, hardware_id: str) -> None:
        """Create the plant's clock, /clock, /diagnostics, services and timers."""
        self.params = params
        self.hardware_id = hardware_id
        self.log = ThrottledLog(self.get_logger())
        self.diag_name = f'{self.get_fully_qualified_name()}: constrained dynamics'
        self.clock = PlantClock(dt, time.monotonic())
        self.paused = bool(params['start_paused'])
        self.fault = None
        self.zero_effort = zero_effort
        self.last_values = None
        self.clear_command()
        self.pub_diag = create_publisher(self, DiagnosticArray, '/diagnostics')
        self.pub_clock = None
        if params['publish_clock']:
            self.pub_clock = create_publisher(self, ClockMessage, '/clock')
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/pause', self._on_pause)
        # Wall-clock timers: with use_sim_time the node's own clock would wait for the /clock
        # this node publishes.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = self.create_timer(1.0 / params['publish_rate_hz'], self._on_tick,
                                       clock=steady)
        self.diag_timer = self.create_timer(1.0 / DIAGNOSTICS_RATE_HZ,
                                            self.publish_diagnostics, clock=steady)

    # --------------------------------------------------------------- commands
    def receive_command(self, effort) -> None:
        """Take a valid effort command, received now."""
        self.command = effort
        self.command_time = time.monotonic()

    def clear_command(self) -> None:
        """Forget the command: zero effort until a new one arrives."""
        self.command = self.zero_effort
        self.command_time = -math.inf
        self.applied = self.zero_effort

    def set_publish_rate(self, rate_hz: float) -> None:
        """Change the tick rate [Hz]."""
        self.timer.timer_period_ns = int(1e9 / rate_hz)

    # ------------------------------------------------------------------ ticks
    def plant_ready(self) -> bool:
        """Tell whether there is a plant to integrate (True unless a subclass waits)."""
        return True

    def _on_tick(self):
        if not self.plant_ready():
            return
        now = time.monotonic()
        period = 1e-9 * self.timer.timer_period_ns
        lifetime = self.params['command_timeout']
        rtf = self.params['real_time_factor']
        running = not self.paused and self.fault is None
        elapsed, stalled = self.clock.tick(now, period, lifetime, rtf, running)
        if stalled:  # this process did not run: the effort did not age meanwhile
            self.command_time = min(self.command_time + stalled, now)
        fresh = now - self.command_time <= lifetime
        self.applied = self.command if fresh else self.zero_effort
        if running:
            self.clock.advance(elapsed, self.clock.deadline(now, period), rtf, self.integrate)
        if self.pub_clock is not None:
            self.pub_clock.publish(ClockMessage(clock=Time(nanoseconds=self.clock.sim_ns())
                                                .to_msg()))
        if self.fault is None:
            self._publish_finite_state()

    def _publish_finite_state(self):
        try:
            values = self.constraint_values()
        except (ArithmeticError, ValueError) as err:
            self.enter_fault(f'the constraint state is not computable: {err}')
            return
        state = self.state_values()
        if not all(math.isfinite(v) for v in list(state) + list(values)):
            self.enter_fault(f'non-finite state {list(state)} or constraint state {values}')
            return
        self.last_values = values
        self.publish_state(values)

    def stamp(self):
        """Return the stamp of the state published now (simulated time with publish_clock)."""
        clock_ns = None if self.pub_clock is not None else self.get_clock().now().nanoseconds
        return Time(nanoseconds=self.clock.stamp_ns(clock_ns)).to_msg()

    def enter_fault(self, reason: str, steps_since_tick: int = 0) -> None:
        """Stop integrating at the last valid state: one ERROR, /diagnostics ERROR."""
        self.fault = reason
        sim_time = (self.clock.steps + steps_since_tick) * self.clock.dt
        self.get_logger().error(
            f'integration stopped at simulated time {sim_time:.6f} s with u = '
            f'{[float(v) for v in self.applied]}: {reason}; call ~/reset to recover')
        self.publish_diagnostics()

    # --------------------------------------------------------------- services
    def _on_reset(self, _request, response):
        try:
            message = self.reset_state()
        except ValueError as err:
            response.success = False
            response.message = f'reset refused: {err}'
            return response
        had_fault = self.fault is not None
        self.fault = None
        self.clear_command()
        self.clock.restart(time.monotonic())
        response.success = True
        response.message = message + (self.FAULT_CLEARED if had_fault else '')
        self.get_logger().info(response.message)
        if had_fault:
            self.publish_diagnostics()
        return response

    def _on_pause(self, request, response):
        was_paused = self.paused
        self.paused = bool(request.data)
        if was_paused and not self.paused:
            self.clock.restart(time.monotonic())  # no catch-up on the paused time
        verb = 'paused' if self.paused else 'running'
        response.success = True
        response.message = (('already ' if was_paused == self.paused else '') + verb
                            + f' at simulated time {self.clock.sim_ns() * 1e-9:.6f} s')
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------ diagnostics
    def publish_diagnostics(self):
        """Publish the plant's status: OK, WARN while behind real time, ERROR while faulted."""
        window, achieved, dropped = self.clock.report(time.monotonic())
        if not self.plant_ready():
            level, text = DiagnosticStatus.STALE, 'waiting for robot_description'
        elif self.fault is not None:
            level, text = DiagnosticStatus.ERROR, f'{self.FAULT_TEXT}: {self.fault}'
        elif dropped:
            level = DiagnosticStatus.WARN
            text = (f'behind real time: {dropped * self.clock.dt:g} s of simulated time '
                    f'dropped in the last {window:.3g} s')
        else:
            level = DiagnosticStatus.OK
            text = 'paused' if self.paused else 'running'
        values = self.diagnostic_values() if self.plant_ready() else {}
        values.update({
            'simulated_time': self.clock.sim_ns() * 1e-9,
            'real_time_factor': float(self.params['real_time_factor']),
            'real_time_factor_achieved': float(achieved),
            'lag': self.clock.dropped_steps * self.clock.dt,
            'paused': self.paused,
        })
        values.update(self.diagnostic_settings())
        status = diagnostic_status(self.diag_name, self.hardware_id, level, text, values)
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(array)

    def on_shutdown(self):
        """Nothing to stop: the plant just stops publishing."""
