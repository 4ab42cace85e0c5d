"""The node's parameter services: a change's model is built off the executor thread.

rclpy's :class:`rclpy.parameter_service.ParameterService` answers ``set_parameters`` and
``set_parameters_atomically`` in the executor's thread, and the node's on-set-parameters
callback rebuilds the model there: reading a ``.xacro`` (up to ``xacro_timeout`` s), a
10 MB description, a build. On the node's single-threaded executor that stalled
joint_states and every service meanwhile. Here those two services are coroutines in a
mutually exclusive callback group of their own (not the node's default group, which a
coroutine waiting would hold: no other callback of the node would run meanwhile):

1. one change at a time: the group runs one of them, the next waits in its queue;
2. ``prepare(changes)`` runs in a thread of its own: :meth:`.model_state.ModelState.prepare`
   reads the file, builds the model and keeps the result (or the refusal) for exactly these
   values; the executor goes on serving meanwhile (woken by ``wake()`` when it is done);
3. rclpy's own callback then sets the parameters; the on-set-parameters callback finds the
   prepared model (:meth:`.model_state.ModelState.parameters_changed`) and answers at once,
   accepting or refusing with the same reason as before.

A change whose values moved meanwhile (another source changed the model) is judged again
in the executor's thread, as before. A ``set_parameters`` request of several parameters
sets them one by one (rclpy's semantics): only the first is prepared.
"""

import threading
from typing import Any, Callable

from rcl_interfaces.msg import Parameter as ParameterMsg
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.parameter import Parameter
from rclpy.parameter_service import ParameterService as RclpyParameterService
from rclpy.task import Future

Changes = dict[str, Any]


class ParameterService(RclpyParameterService):
    """rclpy's six parameter services; the two that set build the model in a thread.

    Args:
        node: the node (made with ``start_parameter_services=False``).
        prepare: ``prepare(changes)`` (name -> new value) builds what the change needs; it
            runs in a thread, and must not raise (what it cannot build is judged again).
        wake: ``wake()`` wakes the node's executor (a guard condition's trigger); called
            from that thread when ``prepare`` is done.

    """

    def __init__(self, node: Any, prepare: Callable[[Changes], None], wake: Callable[[], None]):
        """Create the services on ``node``; the two that set move to a group of their own."""
        self._prepare, self._wake = prepare, wake
        super().__init__(node)
        group = MutuallyExclusiveCallbackGroup()
        setters = (self._set_parameters_callback, self._set_parameters_atomically_callback)
        for service in node.services:
            if service.callback in setters:
                service.callback_group = group
                group.add_entity(service)

    async def _set_parameters_callback(self, request, response):
        await self._prepared(request.parameters[:1])
        return super()._set_parameters_callback(request, response)

    async def _set_parameters_atomically_callback(self, request, response):
        await self._prepared(request.parameters)
        return super()._set_parameters_atomically_callback(request, response)

    async def _prepared(self, messages: list[ParameterMsg]) -> None:
        """Prepare the change of these parameter messages in a thread; return when done."""
        try:
            changes = {m.name: Parameter.from_parameter_msg(m).value for m in messages}
        except Exception:  # a malformed parameter: rclpy's callback refuses it, naming it
            return
        if not changes:
            return
        prepared = Future()

        def work():
            try:
                self._prepare(changes)
            finally:
                prepared.set_result(None)
                self._wake()
        threading.Thread(target=work, name="parameter change", daemon=True).start()
        await prepared
