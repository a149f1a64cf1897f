"""Bench-only probe: the installed task_priority_controller with every callback timed.

    STALLS_TRACE=/tmp/trace.json python bench/controller_traced.py --ros-args ...

Runs the installed controller unchanged, but wraps its callbacks (joint_states, the two
desired velocities, the watchdog, the diagnostics timer, the runtime's wake-up timer) and
registers a ``gc.callbacks`` hook, recording (what, start, end) in ``time.perf_counter``
seconds; at shutdown it writes them to $STALLS_TRACE as JSON.  ``bench/stalls.py`` reads the
file to say what ran during the controller's longest gaps between two joint_states.  Not part
of the package; nothing imports it.
"""

import gc
import json
import os
import time

if __name__ == '__main__':
    import robotics2_ros.nodes.task_priority_controller as controller
    from robotics2_ros.ros import runtime

    events = []
    perf = time.perf_counter
    gc_start = {}

    def on_gc(phase, info):
        if phase == 'start':
            gc_start['t'] = perf()
        else:
            events.append((f'gc{info["generation"]}', gc_start.get('t', perf()), perf()))

    gc.callbacks.append(on_gc)

    def timed(label, fn, zero=None):
        def wrapper(*args, **kwargs):
            t0 = perf()
            try:
                return fn(*args, **kwargs)
            finally:
                # A callback that published a zero command is told apart.
                events.append((label + ('_zero' if zero and zero(args[0]) else ''), t0,
                               perf()))
        return wrapper

    def timed_sub(label, fn, zero=None):
        # One argument: rclpy Jazzy's EventsExecutor (the controller's default) fails on
        # callbacks that take the MessageInfo, so the DDS timestamps that told the transport
        # delay from the wait in the subscription's queue are not available: NaN.
        def wrapper(self, msg):
            t0 = perf()
            try:
                return fn(self, msg)
            finally:
                events.append((label + ('_zero' if zero and zero(self) else ''), t0, perf(),
                               float('nan'), float('nan')))
        return wrapper

    def watchdog_zero(node):
        return node.watchdog_active

    def command_zero(node):
        return node.last_command is not None and not any(node.last_command.qdot)

    cls = controller.TaskPriorityController
    def traced(make, label):
        # The desired-velocity callbacks are made per task: time what the factory returns.
        def traced_factory(self, level, topic):
            return timed(label, make(self, level, topic))
        return traced_factory

    for factory, label in (('_twist_callback', 'ee'), ('_rate_callback', 'height')):
        setattr(cls, factory, traced(getattr(cls, factory), label))
    for name, label, zero in (('_on_joint_states', 'joint_states', command_zero),
                              ('_on_watchdog', 'watchdog', watchdog_zero),
                              ('_publish_diagnostics', 'diagnostics', None)):
        wrap = timed if label in ('watchdog', 'diagnostics') else timed_sub
        setattr(cls, name, wrap(label, getattr(cls, name), zero))
    runtime._wake_up = timed('wake_up', runtime._wake_up)
    shutdown = cls.on_shutdown

    def on_shutdown(self):
        with open(os.environ['STALLS_TRACE'], 'w') as out:
            json.dump(events, out)
        shutdown(self)

    cls.on_shutdown = on_shutdown
    init = cls.__init__

    class _Timed:
        # The publisher's calls timed one by one (the callback's C-side costs).
        def __init__(self, inner, label):
            self._inner, self._label = inner, label

        def __getattr__(self, name):
            attr = getattr(self._inner, name)
            if name not in ('publish', 'get_subscription_count'):
                return attr
            return timed(f'{self._label}.{name}', attr)

    def traced_init(self):
        init(self)
        self.pub_cmd = _Timed(self.pub_cmd, 'pub_cmd')
        self.pub_residuals = _Timed(self.pub_residuals, 'pub_residuals')
        self.law = _TimedLaw(self.law)

    class _TimedLaw:
        def __init__(self, inner):
            self._inner = inner
            self.compute = timed('law.compute', inner.compute)

        def __getattr__(self, name):
            return getattr(self._inner, name)

    cls.__init__ = traced_init
    controller.main()
