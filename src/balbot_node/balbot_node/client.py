"""A program's handle on the running graph: service calls, parameters and waits.

The twin demo, the operator command (``./balbot op``), the benchmark and the
integration tests all talk to the nodes the same way: one rclpy node of
their own, spun in a background thread, so that a call or a wait in the main
thread never has to interleave spinning. :func:`wait_until` is the one way to
wait on a condition: it polls, never sleeps a fixed time, and its timeout
says what was missing.
"""

import os
import threading
import time

from balbot_node.errors import GraphError

__all__ = ['GraphClient', 'READ_RESEND', 'wait_until']

# A read of the graph (list, describe or get parameters) is sent again after this long without an
# answer [s]: see GraphClient.call's resend_after.
READ_RESEND = 1.0


def wait_until(condition, timeout=15.0, what='condition'):
    """Poll ``condition()`` until it is true and return its value; raise TimeoutError after ``timeout`` [s].

    :param what: what was awaited, for the error; a callable is asked at the timeout (so the
        message can say which part is still missing).
    """
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f'{what() if callable(what) else what} (waited {timeout:g} s)')
        time.sleep(0.02)


class GraphClient:
    """An rclpy node spun on a background thread.

    :param name: node name; the process id is appended so that two clients never clash.
    """

    def __init__(self, name):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        if not rclpy.ok():
            rclpy.init()
        self.node = rclpy.create_node(f'{name}_{os.getpid()}')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, name=f'{name}_spin', daemon=True)
        self._thread.start()

    def _spin(self):
        from rclpy.impl.implementation_singleton import rclpy_implementation

        while self._running and self.rclpy.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except rclpy_implementation.InvalidHandle:
                # The main thread destroyed an entity (a service client after its call, the readiness
                # monitor's subscriptions) while this wait set was being built; the next spin builds it
                # without. Uncaught, it ended this thread, and every later call timed out (it once
                # failed the loop benchmark's sim/release, 10 s after the monitor closed).
                continue

    def call(self, service_type, name, request, timeout=10.0, resend_after=None):
        """Call service ``name``; returns the response (the first answer, if the request went out again).

        :param resend_after: only for a request that may be answered twice (a read): send it again
            each time this many seconds pass without an answer. ``wait_for_service`` sees the server,
            but a server that takes the request before its response writer has matched this new
            client's reader drops the answer (rmw_fastrtps: "failed to send response (timeout)"). Under
            load that once lost a parameter read, and the caller waited out its whole timeout.
        :raises GraphError: no such service within ``timeout`` [s], or no answer within it.
        """
        client = self.node.create_client(service_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise GraphError(f'service {self.resolve(name)} is not available (is its node running?)')
            futures = [client.call_async(request)]
            start = time.monotonic()
            while not (answered := [future for future in futures if future.done()]):
                waited = time.monotonic() - start
                if waited > timeout:
                    raise GraphError(f'service {self.resolve(name)} did not answer within {timeout:g} s'
                                     + (f' ({len(futures)} requests sent)' if len(futures) > 1 else ''))
                if resend_after is not None and waited >= resend_after * len(futures):
                    futures.append(client.call_async(request))
                time.sleep(0.005)
            return answered[0].result()
        finally:
            self.node.destroy_client(client)

    def trigger(self, name, timeout=10.0):
        """Call a std_srvs/Trigger service; returns the response."""
        from std_srvs.srv import Trigger

        return self.call(Trigger, name, Trigger.Request(), timeout)

    def set_bool(self, name, value, timeout=10.0):
        """Call a std_srvs/SetBool service; returns the response."""
        from std_srvs.srv import SetBool

        return self.call(SetBool, name, SetBool.Request(data=value), timeout)

    def list_parameters(self, node_name, timeout=10.0):
        """Names of all parameters declared on node ``node_name``."""
        from rcl_interfaces.srv import ListParameters

        response = self.call(ListParameters, f'{node_name}/list_parameters', ListParameters.Request(), timeout,
                             READ_RESEND)
        return list(response.result.names)

    def describe_parameters(self, node_name, names, timeout=10.0):
        """rcl_interfaces/ParameterDescriptor of each of ``names`` on node ``node_name``."""
        from rcl_interfaces.srv import DescribeParameters

        request = DescribeParameters.Request(names=list(names))
        return list(self.call(DescribeParameters, f'{node_name}/describe_parameters', request, timeout,
                              READ_RESEND).descriptors)

    def parameter_values(self, node_name, names, timeout=10.0):
        """rcl_interfaces/ParameterValue of each of ``names`` on node ``node_name`` (its ``type`` included)."""
        from rcl_interfaces.srv import GetParameters

        request = GetParameters.Request(names=list(names))
        return list(self.call(GetParameters, f'{node_name}/get_parameters', request, timeout, READ_RESEND).values)

    def get_parameters(self, node_name, names, timeout=10.0):
        """{name: Python value} of ``names`` on ``node_name``; an undeclared one is None."""
        from rclpy.parameter import parameter_value_to_python

        values = self.parameter_values(node_name, names, timeout)
        return {name: parameter_value_to_python(value) for name, value in zip(names, values, strict=True)}

    def set_parameters(self, node_name, values, timeout=10.0):
        """Set {name: value} on ``node_name``; returns [(name, successful, reason)]."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        parameters = [Parameter(name, value=value).to_parameter_msg() for name, value in values.items()]
        response = self.call(SetParameters, f'{node_name}/set_parameters', SetParameters.Request(parameters=parameters),
                             timeout)
        return [(name, result.successful, result.reason) for name, result in zip(values, response.results, strict=True)]

    def node_names(self):
        """Names of the nodes discovered so far."""
        return self.node.get_node_names()

    def service_provider(self, name, timeout=5.0):
        """The node that serves ``name`` once discovery shows it (``/ns/node``, or ``node`` in the root),
        or None after ``timeout`` [s]: sim_node and emulator_node both serve ``sim/*``."""
        wanted = self.resolve(name)

        def find():
            for node, namespace in self.node.get_node_names_and_namespaces():
                try:
                    services = self.node.get_service_names_and_types_by_node(node, namespace)
                except Exception:  # rclpy raises its C layer's NodeNameNonExistentError for a node just gone
                    continue
                if any(service == wanted for service, _ in services):
                    return node if namespace == '/' else f'{namespace.rstrip("/")}/{node}'
            return None

        try:
            return wait_until(find, timeout, f'a node serving {wanted}')
        except TimeoutError:
            return None

    def resolve(self, name):
        return name if name.startswith('/') else self.node.get_namespace().rstrip('/') + '/' + name

    def close(self):
        self._running = False
        self._thread.join(timeout=2.0)
        self.node.destroy_node()
