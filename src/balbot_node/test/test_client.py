"""balbot_node.client.GraphClient: its spin thread outlives an entity destroyed under it."""

import os
import threading
import time

import pytest

from balbot_node.client import GraphClient, wait_until
from balbot_node.errors import GraphError


def test_an_entity_destroyed_during_a_wait_does_not_end_the_spin_thread():
    from rclpy.impl.implementation_singleton import rclpy_implementation

    client = GraphClient('test_client')
    try:
        spin_once, raised = client.executor.spin_once, threading.Event()

        def destroyed_under_it(timeout_sec=None):
            if not raised.is_set():  # what rclpy raises when a subscription goes while its wait set is built
                raised.set()
                raise rclpy_implementation.InvalidHandle('cannot use Destroyable because destruction was requested')
            spin_once(timeout_sec=timeout_sec)

        client.executor.spin_once = destroyed_under_it
        ticks = []
        client.node.create_timer(0.01, lambda: ticks.append(1))
        wait_until(lambda: raised.is_set() and len(ticks) >= 3, 10.0, 'timer callbacks after the InvalidHandle')
        assert client._thread.is_alive()
    finally:
        client.close()


class LossyServer:
    """A Trigger service that takes every request and answers only from the ``answer_from``-th on.

    Its node is never spun: a thread takes the requests by hand, so the first one is dropped for sure,
    as rmw_fastrtps drops the answer to a client whose response reader it has not matched yet.
    """

    def __init__(self, name, answer_from):
        import rclpy
        from std_srvs.srv import Trigger

        self.node = rclpy.create_node(f'lossy_server_{os.getpid()}')
        self.service = self.node.create_service(Trigger, name, lambda request, response: response)
        self.answer_from, self.taken, self.running = answer_from, 0, True
        self.thread = threading.Thread(target=self.serve, daemon=True)
        self.thread.start()

    def serve(self):
        from std_srvs.srv import Trigger

        while self.running:
            with self.service.handle:
                request, header = self.service.handle.service_take_request(Trigger.Request) or (None, None)
            if header is None:
                time.sleep(0.005)
                continue
            self.taken += 1
            if self.taken >= self.answer_from:
                self.service.send_response(Trigger.Response(success=True, message=f'request {self.taken}'), header)

    def close(self):
        self.running = False
        self.thread.join(2.0)
        self.node.destroy_node()


def test_a_read_whose_answer_was_dropped_is_sent_again_and_the_first_answer_returned():
    from std_srvs.srv import Trigger

    client = GraphClient('test_resend')
    server = LossyServer('/test_resend_lossy', answer_from=2)
    try:
        response = client.call(Trigger, '/test_resend_lossy', Trigger.Request(), timeout=20.0, resend_after=0.2)
        # Under load more than one request may have gone out again before an answer came: any answer but
        # the dropped first one will do.
        assert response.success and int(response.message.split()[-1]) >= 2 and server.taken >= 2
    finally:
        server.close()
        client.close()


def test_without_resend_a_dropped_answer_is_a_timeout_that_says_so():
    from std_srvs.srv import Trigger

    client = GraphClient('test_no_resend')
    server = LossyServer('/test_no_resend_lossy', answer_from=2)
    try:
        with pytest.raises(GraphError, match='did not answer within 1 s'):
            client.call(Trigger, '/test_no_resend_lossy', Trigger.Request(), timeout=1.0)
        wait_until(lambda: server.taken >= 1, 10.0, 'the one request at the server')
        assert server.taken == 1  # a service that may act (sim/push) is never asked twice
    finally:
        server.close()
        client.close()
