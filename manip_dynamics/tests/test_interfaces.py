"""The generated manip_dynamics_interfaces types, used from Python.

Checks every field's name, type and order against the interface definitions, and that the
types serialize and travel over DDS, proving the colcon/rosidl build produced working types.
"""

import math
import time

import numpy
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message, serialize_message

from geometry_msgs.msg import Point, Twist
from manip_dynamics_interfaces.msg import Jacobian, ModelInfo
from manip_dynamics_interfaces.srv import (
    CheckTrajectory,
    ComputeDynamics,
    ComputeJacobian,
    GetModel,
    IdentifyPayload,
    InverseDynamics,
    RetimeTrajectory,
    SetPayload,
    TransformDifferentialMotion,
    TwistToJointVelocities,
)
from std_msgs.msg import Header

JOINT_STATE = 'sensor_msgs/JointState'
DOUBLES = 'sequence<double>'
STRINGS = 'sequence<string>'

#: GetModel's response and ModelInfo, field for field (the first-hour issue's contract).
MODEL_FIELDS = [
    ('success', 'boolean'),
    ('message', 'string'),
    ('robot_name', 'string'),
    ('base_link', 'string'),
    ('tip_link', 'string'),
    ('joint_names', STRINGS),
    ('joint_types', STRINGS),
    ('position_lower', DOUBLES),
    ('position_upper', DOUBLES),
    ('velocity_limits', DOUBLES),
    ('effort_limits', DOUBLES),
    ('acceleration_limits', DOUBLES),
    ('armature', DOUBLES),
    ('frames', STRINGS),
    ('payload_frame', 'string'),
    ('payload', 'geometry_msgs/Inertia'),
    ('total_mass', 'double'),
    ('source', 'string'),
    ('generation', 'uint64'),
]

EXPECTED_FIELDS = {
    Jacobian: [
        ('header', 'std_msgs/Header'),
        ('base_frame', 'string'),
        ('tip_frame', 'string'),
        ('reference_point', 'geometry_msgs/Point'),
        ('joint_names', STRINGS),
        ('data', DOUBLES),
        ('manipulability', 'double'),
        ('condition_number', 'double'),
    ],
    TransformDifferentialMotion.Request: [
        ('motion', 'geometry_msgs/Twist'),
        ('source_frame', 'string'),
        ('target_frame', 'string'),
        ('transform', 'geometry_msgs/Transform'),
        ('joint_state', JOINT_STATE),
    ],
    TransformDifferentialMotion.Response: [
        ('success', 'boolean'),
        ('message', 'string'),
        ('motion', 'geometry_msgs/Twist'),
        ('delta_source', 'double[16]'),
        ('delta_target', 'double[16]'),
        ('motion_transform', 'double[36]'),
    ],
    ComputeJacobian.Request: [
        ('joint_state', JOINT_STATE),
        ('tip_frame', 'string'),
        ('reference_frame', 'string'),
        ('reference_point', 'geometry_msgs/Point'),
    ],
    ComputeJacobian.Response: [
        ('success', 'boolean'),
        ('message', 'string'),
        ('jacobian', 'manip_dynamics_interfaces/Jacobian'),
        ('tip_pose', 'geometry_msgs/Pose'),
    ],
    TwistToJointVelocities.Request: [
        ('twist', 'geometry_msgs/TwistStamped'),
        ('joint_state', JOINT_STATE),
        ('damping', 'double'),
        ('tip_frame', 'string'),
        ('reference_point', 'geometry_msgs/Point'),
    ],
    TwistToJointVelocities.Response: [
        ('success', 'boolean'),
        ('message', 'string'),
        ('joint_names', STRINGS),
        ('velocities', DOUBLES),
        ('manipulability', 'double'),
        ('near_singular', 'boolean'),
    ],
    InverseDynamics.Request: [
        ('joint_names', STRINGS),
        ('positions', DOUBLES),
        ('velocities', DOUBLES),
        ('accelerations', DOUBLES),
        ('tip_wrench', 'geometry_msgs/Wrench'),
        ('tip_wrench_frame', 'string'),
    ],
    InverseDynamics.Response: [
        ('success', 'boolean'),
        ('message', 'string'),
        ('joint_names', STRINGS),
        ('efforts', DOUBLES),
        ('inertial_efforts', DOUBLES),
        ('velocity_efforts', DOUBLES),
        ('gravity_efforts', DOUBLES),
        ('external_efforts', DOUBLES),
        ('mass_matrix', DOUBLES),
    ],
    SetPayload.Request: [
        ('frame', 'string'),
        ('inertia', 'geometry_msgs/Inertia'),
    ],
    SetPayload.Response: [
        ('success', 'boolean'),
        ('message', 'string'),
    ],
    CheckTrajectory.Request: [
        ('trajectory', 'trajectory_msgs/JointTrajectory'),
        ('tip_wrench', 'geometry_msgs/Wrench'),
        ('tip_wrench_frame', 'string'),
    ],
    CheckTrajectory.Response: [
        ('success', 'boolean'),
        ('message', 'string'),
        ('trajectory', 'trajectory_msgs/JointTrajectory'),
        ('peak_effort_ratio', DOUBLES),
        ('peak_velocity_ratio', DOUBLES),
        ('within_limits', 'boolean'),
        ('first_violation', 'int32'),
        ('violation', 'string'),
        ('time_scale', 'double'),
    ],
    ComputeDynamics.Request: [
        ('joint_state', JOINT_STATE),
        ('tip_frame', 'string'),
        ('reference_frame', 'string'),
    ],
    ComputeDynamics.Response: [
        ('success', 'boolean'),
        ('message', 'string'),
        ('joint_names', STRINGS),
        ('mass_matrix', DOUBLES),
        ('coriolis_matrix', DOUBLES),
        ('velocity_efforts', DOUBLES),
        ('gravity_efforts', DOUBLES),
        ('jacobian', 'manip_dynamics_interfaces/Jacobian'),
        ('bias_acceleration', 'double[6]'),
        ('task_inertia', 'double[36]'),
        ('tip_pose', 'geometry_msgs/Pose'),
    ],
    GetModel.Request: [],
    GetModel.Response: MODEL_FIELDS,
    ModelInfo: MODEL_FIELDS,
    RetimeTrajectory.Request: [
        ('trajectory', 'trajectory_msgs/JointTrajectory'),
        ('velocity_scaling', 'double'),
        ('acceleration_scaling', 'double'),
        ('effort_scaling', 'double'),
        ('tip_wrench', 'geometry_msgs/Wrench'),
        ('tip_wrench_frame', 'string'),
        ('sample_period', 'double'),
    ],
    RetimeTrajectory.Response: [
        ('success', 'boolean'),
        ('message', 'string'),
        ('trajectory', 'trajectory_msgs/JointTrajectory'),
        ('duration', 'double'),
        ('peak_effort_ratio', DOUBLES),
        ('peak_velocity_ratio', DOUBLES),
        ('peak_acceleration_ratio', DOUBLES),
        ('binding', STRINGS),
    ],
    IdentifyPayload.Request: [
        ('frame', 'string'),
        ('window', 'double'),
        ('inertia', 'boolean'),
        ('friction', 'boolean'),
        ('apply', 'boolean'),
    ],
    IdentifyPayload.Response: [
        ('success', 'boolean'),
        ('message', 'string'),
        ('inertia', 'geometry_msgs/Inertia'),
        ('standard_deviation', 'double[10]'),
        ('residual_rms', 'double'),
        ('condition_number', 'double'),
        ('samples', 'int32'),
        ('viscous_friction', DOUBLES),
        ('coulomb_friction', DOUBLES),
        ('applied', 'boolean'),
    ],
}


@pytest.mark.parametrize('msg_type', list(EXPECTED_FIELDS), ids=lambda t: t.__qualname__)
def test_fields_names_types_and_order(msg_type):
    assert list(msg_type.get_fields_and_field_types().items()) == EXPECTED_FIELDS[msg_type]
    msg_type()  # every type builds with its defaults


@pytest.mark.parametrize('field, size', [
    ('delta_source', 16), ('delta_target', 16), ('motion_transform', 36),
])
def test_transform_differential_motion_fixed_arrays(field, size):
    response = TransformDifferentialMotion.Response()
    value = getattr(response, field)
    assert value.shape == (size,)
    assert value.dtype == numpy.float64
    assert not value.any()
    setattr(response, field, numpy.arange(size, dtype=numpy.float64))
    assert getattr(response, field).tolist() == list(map(float, range(size)))
    with pytest.raises(AssertionError):
        setattr(response, field, numpy.zeros(size - 1))


def test_float64_fields_reject_non_floats():
    # ROS_PYTHON_CHECK_FIELDS=1 is on in the test run: a wrong type fails, not sent as garbage.
    jacobian = Jacobian()
    with pytest.raises(AssertionError):
        jacobian.manipulability = 1
    with pytest.raises(AssertionError):
        jacobian.data = ['x']


def make_jacobian():
    joint_names = ['joint1', 'joint2']
    return Jacobian(
        header=Header(frame_id='base_link'),
        base_frame='base_link',
        tip_frame='tool0',
        reference_point=Point(x=0.0, y=0.0, z=0.1),
        joint_names=joint_names,
        data=[0.5 * i - 2.0 for i in range(6 * len(joint_names))],
        manipulability=0.25,
        condition_number=math.inf,
    )


def test_jacobian_serialization_round_trip():
    jacobian = make_jacobian()
    wire = serialize_message(jacobian)
    assert isinstance(wire, bytes) and wire
    back = deserialize_message(wire, Jacobian)
    assert back == jacobian
    assert back.data.tolist() == jacobian.data.tolist()
    assert back.condition_number == math.inf
    assert back.reference_point.z == 0.1


def test_service_response_serialization_round_trip():
    response = TransformDifferentialMotion.Response(
        success=True,
        message='ok',
        motion=Twist(),
        delta_source=numpy.linspace(-1.0, 1.0, 16),
        motion_transform=numpy.eye(6).ravel(),
    )
    back = deserialize_message(serialize_message(response), TransformDifferentialMotion.Response)
    assert back == response
    assert back.motion_transform.reshape(6, 6).tolist() == numpy.eye(6).tolist()


def test_jacobian_travels_over_a_topic(ros_context):
    import rclpy

    node = rclpy.create_node('test_interfaces_jacobian', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    try:
        received = []
        node.create_subscription(Jacobian, 'test_interfaces/jacobian', received.append, 10)
        publisher = node.create_publisher(Jacobian, 'test_interfaces/jacobian', 10)
        executor.add_node(node)
        sent = make_jacobian()
        deadline = time.monotonic() + 10.0
        while not received and time.monotonic() < deadline:
            publisher.publish(sent)
            executor.spin_once(timeout_sec=0.1)
        assert received, 'no Jacobian came back over DDS within 10 s'
        assert received[0] == sent
    finally:
        executor.shutdown()
        node.destroy_node()


# --- one place per service ------------------------------------------------------------------


def _interface_services():
    """Return {srv type name: type} of every service manip_dynamics_interfaces defines."""
    import manip_dynamics_interfaces.srv as srv

    return {name: getattr(srv, name) for name in dir(srv)
            if hasattr(getattr(srv, name), 'Request')}


def test_every_srv_has_its_table_entry_client_method_warm_up_and_docs_row():
    """The checklist for adding a service (ros/services.py docstring), step by step.

    Each srv of manip_dynamics_interfaces: an entry of services.SERVICES named as the type in
    snake_case, with a warm-up that gives requests of that type; a method of the client of
    that name with its two converters in client_messages; a row of the services table of
    docs/node.md. A step missing for any srv fails here, naming it.
    """
    import inspect
    import pathlib

    from manip_dynamics import client
    from manip_dynamics.model import Model
    from manip_dynamics.msg_adapters import client_messages as cm
    from manip_dynamics.ros import services
    from sensor_msgs.msg import JointState

    model = Model.from_urdf((pathlib.Path(__file__).parents[1] / 'config' /
                             'two_link_planar.urdf').read_text())
    latest = JointState(name=list(model.joint_names), position=[0.0] * model.n)
    docs = (pathlib.Path(__file__).parents[2] / 'docs' / 'node.md').read_text()
    missing = []
    defined = _interface_services()
    entries = {service.type.__name__: service for service in services.SERVICES}
    for type_name, srv_type in sorted(defined.items()):
        name = client._snake(type_name)
        service = entries.get(type_name)
        if service is None:
            missing.append(f'{type_name}: no entry in ros/services.py SERVICES')
            continue
        if service.name != name or service.type is not srv_type:
            missing.append(f'{type_name}: entry named {service.name!r}, expected {name!r}')
        requests = service.warm_up(model, latest)
        if not requests or not all(isinstance(r, srv_type.Request) for r in requests):
            missing.append(f'{type_name}: its warm-up gives no {type_name} request')
        method = getattr(client.ManipDynamicsClient, name, None)
        if method is None or not callable(method):
            missing.append(f'{type_name}: no client method ManipDynamicsClient.{name}')
        elif f'"{name}"' not in inspect.getsource(method):
            missing.append(f'{type_name}: ManipDynamicsClient.{name} does not call "{name}"')
        for converter in (f'{name}_request', f'{name}_result'):
            if not callable(getattr(cm, converter, None)):
                missing.append(f'{type_name}: no client_messages.{converter}')
        if f'| `~/{name}` | `{type_name}` |' not in docs:
            missing.append(f'{type_name}: no row "| `~/{name}` | `{type_name}` |" in '
                           f'docs/node.md')
    extra = sorted(set(entries) - set(defined))
    missing += [f'{name}: an entry of SERVICES without a .srv' for name in extra]
    assert client.SERVICE_NAMES == tuple(sorted(client._snake(n) for n in defined))
    assert not missing, '\n'.join(missing)
