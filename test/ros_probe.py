"""A test-side rclpy node that publishes, records topics and calls services in the background."""

from collections import defaultdict
import itertools
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from executables import start, stop

_ids = itertools.count()


class Probe:
    """Background-spun node in namespace ``ns`` that records what it subscribes to."""

    def __init__(self, namespace: str):
        self.node = rclpy.create_node(f'probe_{next(_ids)}', namespace=namespace)
        self.namespace = namespace
        self.lock = threading.Lock()
        self.messages = defaultdict(list)
        self.receipt_times = defaultdict(list)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self._running and rclpy.ok():
            self.executor.spin_once(timeout_sec=0.02)

    def subscribe(self, topic, msg_type, depth=100):
        """Record every message on ``topic``; returns nothing, see ``received``."""
        def callback(msg, topic=topic):
            with self.lock:
                self.messages[topic].append(msg)
                self.receipt_times[topic].append(time.monotonic())
        self.node.create_subscription(msg_type, topic, callback, depth)

    def received(self, topic):
        """Copy of the messages recorded on ``topic`` so far."""
        with self.lock:
            return list(self.messages[topic])

    def clear(self, topic=None):
        """Forget recorded messages (of one topic or all)."""
        with self.lock:
            for key in ([topic] if topic else list(self.messages)):
                self.messages[key].clear()
                self.receipt_times[key].clear()

    def publisher(self, topic, msg_type, depth=10):
        """Create a publisher."""
        return self.node.create_publisher(msg_type, topic, depth)

    def wait_for(self, predicate, timeout=10.0, period=0.02):
        """Poll ``predicate`` until true or timeout; return its last value."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            time.sleep(period)
        return predicate()

    def wait_for_messages(self, topic, count=1, timeout=10.0):
        """Wait until ``count`` messages arrived on ``topic``; return them."""
        self.wait_for(lambda: len(self.received(topic)) >= count, timeout)
        msgs = self.received(topic)
        assert len(msgs) >= count, f'{len(msgs)} messages on {topic} after {timeout} s'
        return msgs

    def wait_for_subscribers(self, publisher, count=1, timeout=10.0, settle=0.5):
        """Wait until ``publisher`` is matched by ``count`` subscriptions.

        The publisher can see the match before the subscriber has matched the new writer;
        a message sent in between is lost (volatile durability).  So after a fresh match
        wait ``settle`` seconds more.
        """
        if publisher.get_subscription_count() >= count:
            return
        ok = self.wait_for(lambda: publisher.get_subscription_count() >= count, timeout)
        assert ok, f'no subscriber on {publisher.topic_name} after {timeout} s'
        time.sleep(settle)

    def _request(self, send, what, timeout):
        """Send a parameter request until it is answered (3 tries of ``timeout`` / 3 s).

        Fast DDS can drop a service's reply when the client's reply reader is not matched yet
        ('failed to send response (timeout): client will not receive response', seen on a
        loaded machine although wait_for_services had returned): the request is sent again.
        Parameter requests are idempotent.
        """
        for _ in range(3):
            future = send()
            if self.wait_for(future.done, timeout / 3.0) and future.result() is not None:
                return future.result()
        raise AssertionError(f'{what} got no answer in 3 tries')

    def set_parameters(self, node_name, values: dict, timeout=15.0):
        """Set parameters of a remote node; return the list of SetParametersResult."""
        client = AsyncParameterClient(self.node, node_name)
        assert client.wait_for_services(timeout), f'no parameter services for {node_name}'
        params = [Parameter(k, value=v) for k, v in values.items()]
        return self._request(lambda: client.set_parameters(params),
                             f'set_parameters on {node_name}', timeout).results

    def get_parameters(self, node_name, names, timeout=15.0):
        """Get parameter values of a remote node as a dict of Python values."""
        client = AsyncParameterClient(self.node, node_name)
        assert client.wait_for_services(timeout), f'no parameter services for {node_name}'
        result = self._request(lambda: client.get_parameters(list(names)),
                               f'get_parameters on {node_name}', timeout)
        return {n: parameter_value_to_python(v) for n, v in zip(names, result.values)}

    def call(self, srv_type, name, request, timeout=10.0):
        """Call a service and return its response."""
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout), f'service {name} not available'
        future = client.call_async(request)
        assert self.wait_for(future.done, timeout), f'service {name} timed out'
        return future.result()

    def close(self):
        """Stop spinning and destroy the node."""
        self._running = False
        self._thread.join(5)
        self.executor.remove_node(self.node)
        self.node.destroy_node()


class Suite:
    """Processes started for one test; all stopped (Ctrl-C) and checked at teardown."""

    def __init__(self, tmp_path, namespace):
        self.tmp_path = tmp_path
        self.namespace = namespace
        self.procs = {}

    def start(self, name, *args, params_file=None, params=None, namespace=None, remaps=()):
        """Start executable ``name`` in the test namespace; returns the Popen."""
        ros_args = ['-r', f'__ns:={namespace or self.namespace}']
        for remap in remaps:
            ros_args += ['-r', remap]
        if params_file:
            ros_args += ['--params-file', str(params_file)]
        for key, value in (params or {}).items():
            ros_args += ['-p', f'{key}:={value}']
        log = self.tmp_path / f'{name}.log'
        proc = start(name, *args, ros_args=ros_args, log_path=log)
        self.procs[name] = (proc, log)
        return proc

    def log(self, name):
        """Text the process has written so far."""
        return self.procs[name][1].read_text(errors='replace')

    def stop_all(self):
        """Ctrl-C every process; return {name: (exit code, log text)}."""
        results = {}
        for name, (proc, log) in self.procs.items():
            code = stop(proc)
            results[name] = (code, log.read_text(errors='replace'))
        return results
