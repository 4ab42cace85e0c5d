"""Answers that rclpy could not deliver, sent again for up to a second.

A server's first answer to a client discovered a moment ago can be lost: rmw_fastrtps waits
up to the reply writer's max_blocking_time (100 ms) for the client's reply reader to match,
then gives up (``RMW_RET_TIMEOUT``, "client will not receive response"); rclpy's
``Service.send_response`` does not raise then, it issues a RuntimeWarning ("failed to send
response (timeout): client will not receive response", rclpy's service.cpp) and returns. A
plain client that calls once waits forever for that answer (seen once in about 40 fresh
starts). So every service of the node sends through :class:`AnswerSender`: a send that
rclpy reports that way is tried again by a timer at :data:`RESEND_AFTER` s after it failed
(the executor serves everything else between the tries; a try still unmatched waits up to
the 100 ms again), then, if it never went out, one error line is logged. Nothing else is
changed: a client that is gone is rmw's "delivered" (nothing to resend), and an answer sent
twice reaches a client once at most (rclpy's client drops a reply it no longer waits for).

The warning is seen through :func:`warnings.showwarning`, the documented hook: the node
installs its own (:func:`_install`), which takes rclpy's send warnings of a thread that is
sending through :func:`delivered` and passes every other warning to the hook it replaced; a
filter ``always`` for that warning makes every one reach it (Python's default shows one per
code location, once).
"""

import re
import threading
import time
import warnings

from rclpy.exceptions import InvalidHandle

#: What rclpy's RuntimeWarning of an answer not delivered starts with.
NOT_SENT = "failed to send response (timeout)"
#: s after a failed send: when it is tried again; after the last, given up.
RESEND_AFTER = (0.05, 0.15, 0.35, 0.65, 1.0)
TICK = 0.05  # s between the timer's looks while an answer waits to be sent again

_local = threading.local()  # .sink: the list a send in this thread collects its failures in
_replaced: list = []  # the showwarning hook that _show replaced (passes other warnings to it)


def _show(message, category, filename, lineno, file=None, line=None):
    """Keep rclpy's send warning of a send in :func:`delivered`; pass on the others."""
    sink = getattr(_local, "sink", None)
    if sink is not None and issubclass(category, RuntimeWarning) and \
            str(message).startswith(NOT_SENT):
        sink.append(str(message))
        return
    if getattr(_local, "showing", False) or not _replaced:
        return  # a hook that called this one back: it shows the warning itself
    _local.showing = True
    try:
        _replaced[0](message, category, filename, lineno, file, line)
    finally:
        _local.showing = False


def _install():
    """Make :func:`_show` the warnings hook and the send warning's filter ``always``, first.

    Checked at every send: a test's warnings.catch_warnings, or logging.captureWarnings,
    may have put back another hook or other filters since.
    """
    if warnings.showwarning is not _show:
        _replaced[:] = [warnings.showwarning]
        warnings.showwarning = _show
    first = warnings.filters[0] if warnings.filters else None
    if first is None or first[0] != "always" or first[1] is None or \
            first[1].pattern != _PATTERN or first[2] is not RuntimeWarning:
        warnings.filterwarnings("always", message=_PATTERN, category=RuntimeWarning)


_PATTERN = re.escape(NOT_SENT)


def delivered(send, response, header):
    """Send ``response`` with ``send(response, header)``; return False if rclpy says it was not.

    Returns (False, rclpy's text) or (True, "").
    """
    _install()
    sink = _local.sink = []
    try:
        send(response, header)
    finally:
        _local.sink = None
    return (False, sink[0]) if sink else (True, "")


class AnswerSender:
    """Sends the answers of a node's services; one rclpy could not deliver goes again.

    One per node, used by the thread that spins that node (its timer runs there too).

    Args:
        node: the node whose services' answers it sends (its timer is made on it).
        log: the logger of the lines it writes (the node's).

    """

    def __init__(self, node, log):
        """Nothing waits to be sent yet."""
        self.node, self.log = node, log
        self.pending = []  # [service, send, response, header, failed at, tries, why]
        self.timer = None  # while an answer waits to be sent again

    def wrap(self, service):
        """Send ``service``'s answers through this sender."""
        send = service.send_response

        def send_response(response, header):
            self.send(service, send, response, header)
        service.send_response = send_response  # what the executor calls after the callback

    def send(self, service, send, response, header):
        """Send an answer; keep it to be sent again if rclpy could not deliver it."""
        ok, why = delivered(send, response, header)
        if ok:
            return
        self.pending.append([service, send, response, header, time.monotonic(), 0, why])
        if self.timer is None:
            self.timer = self.node.create_timer(TICK, self._resend)

    def _resend(self):
        """Try again the answers that are due; give up on one after its last try."""
        now = time.monotonic()
        for item in list(self.pending):
            service, send, response, header, failed_at, tries, why = item
            if now - failed_at < RESEND_AFTER[tries]:
                continue
            item[5] = tries = tries + 1
            try:
                ok, again = delivered(send, response, header)
            except InvalidHandle:  # the service is gone (the node stops): nothing to send
                self.pending.remove(item)
                continue
            if ok:
                self.pending.remove(item)
                self.log.info(f"{service.srv_name}: an answer not delivered at first ({why}) "
                              f"was delivered {now - failed_at:.2f} s later")
            elif tries == len(RESEND_AFTER):
                self.pending.remove(item)
                self.log.error(f"{service.srv_name}: an answer could not be delivered, sent "
                               f"{tries + 1} times over {now - failed_at:.2f} s ({again}); "
                               f"the client has to call again")
        if not self.pending:
            self.node.destroy_timer(self.timer)
            self.timer = None
