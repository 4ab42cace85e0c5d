#!/usr/bin/env python3
"""The benchmark suite (make bench): library against Pinocchio, node against the floor, start.

Each part is its own script so it can be run alone; this runs them in turn and says
how long each took (the suite's budget: 15 minutes). --quick goes to the library
part; every other argument to the node part (scripts/bench_node.py --help).

    bench.py [--quick] [--duration 5] [--rounds 3] [--node EXECUTABLE] ...
"""

import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
BUDGET = 900.0  # s: make bench runs in under 15 minutes

if __name__ == "__main__":
    library_args = [a for a in sys.argv[1:] if a == "--quick"]
    node_args = [a for a in sys.argv[1:] if a != "--quick"]
    status, times, start = 0, [], time.monotonic()
    parts = (("bench_library.py", library_args), ("bench_node.py", node_args),
             ("bench_trajectory.py", []), ("bench_start.py", []))
    for part, args in parts:
        path = os.path.join(HERE, part)
        if not os.path.exists(path):
            print(f"bench: {part} is missing", file=sys.stderr)
            status = 1
            continue
        print(f"\n######## {part}\n", flush=True)
        t0 = time.monotonic()
        status |= subprocess.call([sys.executable, path] + args)
        times.append(f"{part} {time.monotonic() - t0:.0f} s")
    total = time.monotonic() - start
    print(f"\nbench: {'; '.join(times)}; in all {total:.0f} s ({total / 60:.1f} min, "
          f"{'within' if total <= BUDGET else 'OVER'} the {BUDGET / 60:.0f}-minute budget)")
    sys.exit(status)
