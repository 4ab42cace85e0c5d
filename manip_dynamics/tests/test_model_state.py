"""ModelState, the model's life in the node, driven without DDS: plain values, a list logger.

Where the model comes from (parameter > file > topic), a refused change that keeps the old
model and names the parameter first, the payload carried over reloads and kept across a
withdrawn model, the generation counter and the change hook, and the loader thread for the
topic's descriptions (a real thread, a guard that is a threading.Event).
"""

import pathlib
import threading

import numpy as np
import pytest

from manip_dynamics.ros import parameters
from manip_dynamics.ros.model_state import DescriptionLoader, ModelState, build_robot
from manip_dynamics.ros.robot import Payload

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"
PUMA = (CONFIG / "puma560.urdf").read_text()
TWO_LINK = (CONFIG / "two_link_planar.urdf").read_text()
LOAD = Payload("tool0", 2.0, np.array([0.0, 0.0, 0.1]), np.eye(3) * 0.01)


class Log:
    """Keeps what ModelState says, by level."""

    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(("info", text))

    def warning(self, text):
        self.lines.append(("warning", text))

    def error(self, text):
        self.lines.append(("error", text))

    def said(self, level, words):
        return any(lv == level and words in text for lv, text in self.lines)


class Guard:
    """Stands for the node's guard condition: the loader triggers it when a build is done."""

    def __init__(self):
        self.done = threading.Event()

    def trigger(self):
        self.done.set()


def make_state(**values):
    """Return (state, log, values dict the state reads as the node's parameters, changes)."""
    current = dict(parameters.defaults(), **values)
    log = Log()
    changes = []
    state = ModelState(log, lambda: dict(current), topic="/robot_description")
    state.on_change = lambda: changes.append(state.generation)
    return state, log, current, changes


def apply(state, current, **changes):
    """Change parameters as the node does: ask the state, then (if accepted) set them."""
    reason = state.parameters_changed(changes)
    if reason is None:
        current.update(changes)
    return reason


def test_a_description_parameter_gives_the_model_at_start():
    state, log, _, changes = make_state(robot_description=PUMA, tip_link="tool0")
    state.start()
    assert state.robot is not None and state.robot.model.n == 6
    assert state.generation == 1 and changes == [1] and state.robot.generation == 1
    assert log.said("info", "model from parameter: 'puma560' base_link -> tool0, 6 joints")


def test_without_a_description_it_waits_for_the_topic_and_says_so():
    state, log, _, _ = make_state()
    state.start()
    assert state.robot is None
    assert "waiting for a URDF on /robot_description" in state.refusal()
    assert log.said("info", "no model: no robot_description yet")


def test_a_refused_parameter_keeps_the_model_and_is_named_first():
    state, log, current, _ = make_state(robot_description=PUMA, tip_link="tool0")
    state.start()
    before = state.robot
    reason = apply(state, current, observer_gain=-1.0)
    assert reason is not None and reason.startswith("observer_gain"), reason
    assert state.robot is before and state.generation == 1
    assert apply(state, current, tip_link="no_such_link").startswith("tip_link")


def test_a_refused_file_parameter_value_is_named_first_too(tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(PUMA)
    state, _, current, _ = make_state(robot_description_file=str(path), tip_link="tool0")
    state.start()
    assert state.robot is not None and state.robot.source == "file"
    reason = apply(state, current, observer_gain=-1.0)
    assert reason.startswith("observer_gain"), reason  # not the file's long prefix
    broken = tmp_path / "broken.urdf"
    broken.write_text(PUMA.replace("</robot>", ""))
    reason = apply(state, current, robot_description_file=str(broken))
    assert reason.startswith(f"{parameters.FILE_PARAMETER} "), reason


def test_the_payload_is_carried_over_a_reload_and_each_change_counts():
    state, log, current, changes = make_state(robot_description=PUMA, tip_link="tool0")
    state.start()
    state.set_robot(state.robot.carrying(LOAD))
    assert state.payload is LOAD and state.generation == 2
    assert apply(state, current, observer_gain=20.0) is None  # a rebuild of the same model
    assert state.robot.payload is LOAD and state.robot.parameters["observer_gain"] == 20.0
    assert changes == [1, 2, 3]
    # A chain without that frame drops it, and says so.
    assert apply(state, current, robot_description=TWO_LINK, tip_link="") is None
    assert state.robot.payload is None and state.payload is None
    assert log.said("warning", "payload of 2 kg on 'tool0' dropped")


def test_a_withdrawn_model_keeps_the_payload_for_the_topic_model_that_follows():
    """The file emptied, the same URDF later on the topic: the payload comes back, said."""
    state, log, current, changes = make_state(robot_description=PUMA, tip_link="tool0")
    guard = Guard()
    state.loader = DescriptionLoader(lambda xml, values: build_robot(xml, "topic", values),
                                     guard)
    try:
        state.start()
        state.set_robot(state.robot.carrying(LOAD))
        assert apply(state, current, robot_description="") is None
        assert state.robot is None and state.payload is LOAD
        assert log.said("error", "is kept for the next model")
        state.description_arrived(PUMA)
        assert guard.done.wait(30.0), "the loader built nothing within 30 s"
        state.model_built()
        assert state.robot is not None and state.robot.source == "topic"
        assert state.robot.payload is LOAD
        assert changes == [1, 2, 3, 4] and state.robot.generation == 4
    finally:
        state.loader.stop()


def test_a_description_on_the_topic_waits_while_a_parameter_wins():
    state, _, _, _ = make_state(robot_description=PUMA, tip_link="tool0")
    guard = Guard()
    state.loader = DescriptionLoader(lambda xml, values: pytest.fail("built"), guard)
    try:
        state.start()
        before = state.robot
        state.description_arrived(TWO_LINK)
        assert not guard.done.wait(0.2)
        state.model_built()
        assert state.robot is before and state.topic_xml == TWO_LINK
    finally:
        state.loader.stop()


def test_the_latest_joint_state_is_dropped_when_it_does_not_fit_a_new_model():
    from sensor_msgs.msg import JointState

    state, _, current, _ = make_state(robot_description=TWO_LINK)
    state.start()
    state.latest = JointState(name=["joint1", "joint2"], position=[0.0, 0.0])
    assert apply(state, current, observer_gain=10.0) is None  # the same model: kept
    assert state.latest is not None
    assert apply(state, current, robot_description=PUMA, tip_link="tool0") is None
    assert state.latest is None  # joint3..joint6 missing: not this model's state


def test_a_prepared_change_is_taken_as_built_and_a_stale_one_is_judged_again(monkeypatch):
    """prepare() (the parameter service's thread) builds; parameters_changed takes it.

    Only for exactly the values, change and generation it was prepared for: a change that
    differs, or a model that changed meanwhile (generation), is built again here.
    """
    from manip_dynamics.ros import model_state

    state, log, current, _ = make_state(robot_description=PUMA, tip_link="tool0")
    state.start()
    builds = []
    real = model_state.build_robot
    monkeypatch.setattr(model_state, "build_robot",
                        lambda *args, **kwargs: builds.append(1) or real(*args, **kwargs))
    state.prepare({"tip_link": "link6"})
    assert len(builds) == 1
    assert apply(state, current, tip_link="link6") is None  # the prepared model, no build
    assert len(builds) == 1 and state.robot.model.tip_link == "link6"
    state.prepare({"tip_link": "nowhere"})  # a refusal is prepared too, and given as is
    reason = apply(state, current, tip_link="nowhere")
    assert len(builds) == 2 and reason is not None and "nowhere" in reason, reason
    state.prepare({"tip_link": "tool0"})
    state.set_robot(state.robot)  # the model changed meanwhile (generation + 1)
    assert apply(state, current, tip_link="tool0") is None
    assert len(builds) == 4 and state.robot.model.tip_link == "tool0"  # built again
    state.prepare({"tip_link": "link6"})
    assert apply(state, current, tip_link="link5") is None  # another change: built here
    assert len(builds) == 6 and state.robot.model.tip_link == "link5"
