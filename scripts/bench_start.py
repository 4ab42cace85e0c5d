#!/usr/bin/env python3
"""Start benchmark: from launching the node to its first answer, median of several starts.

Each start launches the installed executable on the PUMA 560 of config/puma560.yaml (in a
namespace of its own, so that no start hears the previous one) and, from this process
(rclpy imported and initialised before the launch, so its own start is not counted),
calls ~/compute_jacobian at q = 0 with a :class:`manip_dynamics.client.ManipDynamicsClient`
until it answers. Printed per start and as medians, in seconds after the launch:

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


def one_start(node, executable, namespace):
    """Launch the node once; return (model_from, first_answer, node_cpu) [s] and its log."""
    from manip_dynamics.client import ManipDynamicsClient

    client = ManipDynamicsClient(node, namespace, joint_names=JOINTS, timeout=TIMEOUT)
    lines, model_from = [], []
    started = time.monotonic()
    process = subprocess.Popen([executable, "--ros-args", "-r", f"__ns:={namespace}",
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
        client.compute_jacobian(np.zeros(len(JOINTS)))
        first_answer = time.monotonic() - started
        node_cpu = cpu_seconds(process.pid)
    finally:
        client.destroy()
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
    """Run the starts, print each and the medians; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=5, help="launches (default 5)")
    parser.add_argument("--executable", default=EXECUTABLE, help="the node's executable")
    parser.add_argument("--log", action="store_true", help="print each start's node log")
    args = parser.parse_args()

    import rclpy

    rclpy.init()
    node = rclpy.create_node("bench_start")
    model_times, answer_times, cpu_times = [], [], []
    try:
        for i in range(args.starts):
            model_from, first_answer, node_cpu, log = one_start(
                node, args.executable, f"/bench_start{os.getpid()}_{i}")
            model_times.append(model_from)
            answer_times.append(first_answer)
            cpu_times.append(node_cpu)
            print(f"start {i + 1}: launch -> 'model from' {model_from:.2f} s -> first answer "
                  f"{first_answer:.2f} s (node CPU {node_cpu:.2f} s)", flush=True)
            if args.log:
                print(log, flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f"bench_start: median of {args.starts} starts: launch -> 'model from' "
          f"{statistics.median(model_times):.2f} s -> first answer "
          f"{statistics.median(answer_times):.2f} s (spread {min(answer_times):.2f}-"
          f"{max(answer_times):.2f} s); node CPU {statistics.median(cpu_times):.2f} s; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
