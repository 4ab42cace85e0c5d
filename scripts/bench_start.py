#!/usr/bin/env python3
"""Start benchmark: from launching the node to its first answer, median of several starts.

Each start launches the installed executable on the PUMA 560 of config/puma560.yaml (in a
namespace of its own, so that no start hears the previous one) and, from this process
(rclpy imported and a context of its own initialised before the launch, so its own start
is not counted), calls ~/compute_jacobian at q = 0 with a
:class:`manip_dynamics.client.ManipDynamicsClient` until it answers. Each start of the node
is followed by one of the reference (:data:`FLOOR`, a bare rclpy node). Printed per start
and as medians, in seconds after the launch:

- ``model from``: the node's log line saying its first model is built (read from its
  output; the time the line reaches this process);
- ``first answer``: the jacobian's answer in this process;
- ``node CPU``: the node process's CPU time (user + system, from /proc) at the first
  answer: what the start costs whatever else the machine runs (on a busy machine the wall
  times above stretch, this does not).

Then the node is stopped with SIGINT. Needs a filled kernel cache (scripts/setup.sh fills
it) and the build in install/; run through scripts/in-env, discovery on loopback:

    scripts/in-env python scripts/bench_start.py [--starts 5] [--executable PATH]
"""

import argparse
import os
import signal
import statistics
import subprocess
import sys
import threading
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXECUTABLE = os.path.join(ROOT, "install", "manip_dynamics", "lib", "manip_dynamics",
                          "manip_dynamics_node")
PARAMS = os.path.join(ROOT, "install", "manip_dynamics", "share", "manip_dynamics", "config",
                      "puma560.yaml")
JOINTS = [f"joint{i}" for i in range(1, 7)]  # config/puma560.urdf's chain
TIMEOUT = 60.0  # s a start may take before it counts as failed


def cpu_seconds(pid):
    """Return the user + system CPU time of process ``pid`` [s] (Linux /proc), or NaN."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


#: The reference: a bare rclpy node of the same name answering ~/compute_jacobian with an
#: empty reply (a refusal to the client, an answer all the same), started the same way.
FLOOR = """
import rclpy
from rclpy.executors import ExternalShutdownException
from manip_dynamics_interfaces.srv import ComputeJacobian
rclpy.init()
node = rclpy.create_node("manip_dynamics")
node.create_service(ComputeJacobian, "~/compute_jacobian", lambda request, response: response)
print("model from: none (the floor)", flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def one_start(command, namespace):
    """Launch ``command`` once; return (model_from, first_answer, node_cpu) [s] and its log.

    The client is a node of a context of its own, made before the launch: a client that
    outlived the previous start's node still holds that participant, and a new one on the
    same ports was then discovered 2-3 s late in 6 of 8 starts, a bare rclpy node too.
    """
    import rclpy

    from manip_dynamics.client import ManipDynamicsClient, ManipDynamicsError

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_start", context=context)
    client = ManipDynamicsClient(node, namespace, joint_names=JOINTS, timeout=TIMEOUT)
    lines, model_from = [], []
    started = time.monotonic()
    process = subprocess.Popen(command + ["--ros-args", "-r", f"__ns:={namespace}",
                                          "--params-file", PARAMS],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def read():
        for line in process.stdout:
            if not model_from and "model from" in line:
                model_from.append(time.monotonic() - started)
            lines.append(line)
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        try:
            client.compute_jacobian(np.zeros(len(JOINTS)))
        except ManipDynamicsError:
            if "-c" not in command:  # the floor refuses; the node must answer
                raise
        first_answer = time.monotonic() - started
        node_cpu = cpu_seconds(process.pid)
    finally:
        client.destroy()
        node.destroy_node()
        context.try_shutdown()
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        reader.join(timeout=5.0)
    if not model_from:
        raise RuntimeError("no 'model from' line in the node's log:\n" + "".join(lines))
    return model_from[0], first_answer, node_cpu, "".join(lines)


def main():
    """Run the starts, node and floor in turn, print each and the medians; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=5, help="launches of each (default 5)")
    parser.add_argument("--executable", default=EXECUTABLE, help="the node's executable")
    parser.add_argument("--log", action="store_true", help="print each start's node log")
    args = parser.parse_args()
    commands = {"node": [args.executable], "floor": [sys.executable, "-c", FLOOR]}
    times = {name: ([], [], []) for name in commands}
    for i in range(args.starts):
        for name, command in commands.items():
            result = one_start(command, f"/bench_start{os.getpid()}_{name}{i}")
            for kept, value in zip(times[name], result[:3]):
                kept.append(value)
            model_from, first_answer, node_cpu, log = result
            print(f"start {i + 1} {name:5s}: launch -> 'model from' {model_from:.2f} s -> "
                  f"first answer {first_answer:.2f} s (CPU {node_cpu:.2f} s)", flush=True)
            if args.log:
                print(log, flush=True)
    medians = {name: [statistics.median(values) for values in kept]
               for name, kept in times.items()}
    (model_from, answer, cpu), (_, floor, floor_cpu) = medians["node"], medians["floor"]
    answers = times["node"][1]
    print(f"bench_start: median of {args.starts} starts: launch -> 'model from' "
          f"{model_from:.2f} s -> first answer {answer:.2f} s (spread {min(answers):.2f}-"
          f"{max(answers):.2f} s; target <= 1.5 s: {'MET' if answer <= 1.5 else 'MISSED'}); "
          f"node CPU {cpu:.2f} s; a bare rclpy node's first answer {floor:.2f} s (CPU "
          f"{floor_cpu:.2f} s), node - floor {answer - floor:.2f} s; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
