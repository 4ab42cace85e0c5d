#!/usr/bin/env python3
"""Library benchmark (one call and batched): manip_dynamics against Pinocchio, same process.

Run it in the project environment (Pinocchio and example-robot-data are test requirements):

    scripts/in-env python scripts/bench_library.py [--quick] [--arms] [--keep-openblas-env]

1. One state per call, on the Panda (panda_link0 -> panda_hand), the UR5 (base_link -> tool0)
   and random revolute chains of 2, 7, 14 and 30 joints: forward kinematics, the tip Jacobian
   in base axes and in tool axes, RNEA, the mass matrix and the gravity torques. Each of our
   figures stands beside Pinocchio's on exactly the same chain (a reduced Pinocchio model, see
   tests/chains.py PinChain), with the ratio ours / Pinocchio and, on the two arms, the
   target of issue #25 beside it (<= 3x; moonshot 2x).
2. Batched, on the Panda and the UR5, the same six figures: N = 1, 10, 100 and 10 000 states
   in one call of ours, per state, against Pinocchio called in a Python loop over the same N
   states, per state (target at N = 10 000: <= 1x).

--arms: only the two arms (no random chains, no scaling target, no payload identification),
for repeated runs while working on the one-call figures.

How it measures: time.perf_counter around blocks of calls (a block lasts a few ms; the
garbage collector is off inside a block); the per-call time of a block is its time / calls.
After a warm-up, blocks of ours and of Pinocchio's alternate, so both see the same machine;
each figure is the median over blocks with the 10th-90th percentile spread. Ratios are the
ratio of the medians.

The Pinocchio references are the calls a user would make: framesForwardKinematics (all joint
and frame placements), computeFrameJacobian (kinematics included) in LOCAL_WORLD_ALIGNED for
base axes and LOCAL for tool axes, rnea, crba, computeGeneralizedGravity. In the batched loop
Pinocchio's results stay in its Data (not copied out), so the loop is its best case.

OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE, when set (some of these machines set them for old
OpenBLAS builds), slow a current numpy; this script re-runs itself without them unless
--keep-openblas-env is given, and prints the BLAS kernel that runs. Tests and CI keep them.
"""

import os
import sys

_OPENBLAS_VARS = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")

if __name__ == "__main__" and "--keep-openblas-env" not in sys.argv and \
        any(name in os.environ for name in _OPENBLAS_VARS):
    # Before numpy is imported: OpenBLAS reads these when it loads.
    _env = {k: v for k, v in os.environ.items() if k not in _OPENBLAS_VARS}
    _env["BENCH_UNSET_OPENBLAS"] = " ".join(f"{k}={os.environ[k]}" for k in _OPENBLAS_VARS
                                            if k in os.environ)
    os.execve(sys.executable, [sys.executable] + sys.argv, _env)

import argparse  # noqa: E402
import gc  # noqa: E402
import glob  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from typing import NamedTuple  # noqa: E402

import numpy as np  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "manip_dynamics"))
sys.path.insert(0, os.path.join(ROOT, "manip_dynamics", "tests"))

import pinocchio as pin  # noqa: E402
from chains import PinChain, load_arm, random_chain  # noqa: E402

from manip_dynamics import dynamics, kinematics  # noqa: E402

SYNTHETIC = (2, 7, 14, 30)
BATCHES = (1, 10, 100, 10_000)


# --- timing ---------------------------------------------------------------------------------


class Stats(NamedTuple):
    """Per-call time over blocks [s]: median and the 10th / 90th percentiles."""

    median: float
    p10: float
    p90: float


def _block(fn, calls):
    """Return the time [s] per call of one block of ``calls`` calls of fn()."""
    gc_was_on = gc.isenabled()
    gc.disable()
    try:
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        return (time.perf_counter() - start) / calls
    finally:
        if gc_was_on:
            gc.enable()


def _calls_per_block(fn, block_time):
    """Return how many calls of fn() last about ``block_time`` [s] (after a warm-up).

    The warm-up call comes first: a first call may load a kernel from the cache (0.1-0.5 s),
    which would otherwise make every block of fn a single cold call.
    """
    fn()
    calls = 1
    while True:
        per_call = _block(fn, calls)
        if per_call * calls >= block_time / 4 or calls >= 1 << 20:
            return max(1, int(round(block_time / per_call)))
        calls *= 4


def compare(fns, rounds, block_time, per=1):
    """Time every fn of ``fns`` in alternating blocks; return a Stats per fn, per ``per`` items.

    Each fn is warmed up (and its block size calibrated) first; then ``rounds`` times, one
    block of each in turn. ``per`` divides the times (e.g. the N states of a batch).
    """
    calls = [_calls_per_block(fn, block_time) for fn in fns]
    samples = [[] for _ in fns]
    for _ in range(rounds):
        for fn, count, out in zip(fns, calls, samples):
            out.append(_block(fn, count) / per)
    return [Stats(float(np.median(s)), float(np.percentile(s, 10)), float(np.percentile(s, 90)))
            for s in samples]


def fmt_time(seconds):
    """Return a time with a unit chosen for it (ns, µs, ms)."""
    for unit, scale in (("ns", 1e-9), ("µs", 1e-6), ("ms", 1e-3)):
        if seconds < 1000 * scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds:.3g} s"


def fmt_stats(stats):
    """Return 'median (p10-p90)' in the median's unit."""
    for unit, scale in (("ns", 1e-9), ("µs", 1e-6), ("ms", 1e-3), ("s", 1.0)):
        if stats.median < 1000 * scale or unit == "s":
            return (f"{stats.median / scale:.3g} {unit} "
                    f"({stats.p10 / scale:.3g}–{stats.p90 / scale:.3g})")


# --- the chains -----------------------------------------------------------------------------


class Case:
    """A chain, its Pinocchio twin and random states mapped to both joint vectors."""

    def __init__(self, label, xml, model, seed, batch):
        """Build the Pinocchio twin and ``batch`` random states (q, q̇, q̈)."""
        self.label, self.model = label, model
        self.pc = PinChain(xml, model)
        self.pin_model, self.pin_data = self.pc.pin_model, self.pc.pin_data
        self.tip = self.pc.frame_id(model.tip_link)
        rng = np.random.default_rng(seed)
        self.Q, self.QD, self.QDD = (rng.uniform(-1.5, 1.5, size=(batch, model.n))
                                     for _ in range(3))
        self.q, self.qd, self.qdd = self.Q[0], self.QD[0], self.QDD[0]
        # Pinocchio's vectors for every state (continuous joints are (cos, sin) there).
        self.PQ = [self.pc.q(x) for x in self.Q]
        self.PV = [self.pc.v(x) for x in self.QD]
        self.PA = [self.pc.a(x) for x in self.QDD]
        # Same gravity as ours: ours is given in base_link axes, Pinocchio's in its world.
        base_rotation = self.pc.world_pose(self.q, model.base_link)[:3, :3]
        self.pin_model.gravity = pin.Motion(base_rotation @ dynamics.DEFAULT_GRAVITY,
                                            np.zeros(3))

    def figures(self):
        """Return [(figure, ours(), pinocchio())] for one state per call."""
        m, M, D, tip = self.model, self.pin_model, self.pin_data, self.tip
        q, qd, qdd = self.q, self.qd, self.qdd
        pq, pv, pa = self.PQ[0], self.PV[0], self.PA[0]
        return [
            ("FK", lambda: kinematics.forward_kinematics(m, q),
             lambda: pin.framesForwardKinematics(M, D, pq)),
            ("J base", lambda: kinematics.jacobian(m, q, m.tip_link, m.base_link),
             lambda: pin.computeFrameJacobian(M, D, pq, tip, pin.LOCAL_WORLD_ALIGNED)),
            ("J tool", lambda: kinematics.jacobian(m, q, m.tip_link, m.tip_link),
             lambda: pin.computeFrameJacobian(M, D, pq, tip, pin.LOCAL)),
            ("RNEA", lambda: dynamics.rnea(m, q, qd, qdd),
             lambda: pin.rnea(M, D, pq, pv, pa)),
            ("mass matrix", lambda: dynamics.mass_matrix(m, q),
             lambda: pin.crba(M, D, pq)),
            ("gravity", lambda: dynamics.gravity_term(m, q),
             lambda: pin.computeGeneralizedGravity(M, D, pq)),
        ]

    def check(self):
        """Return the largest |ours - Pinocchio's| / (1 + |Pinocchio's|) at the first state.

        A benchmark of two computations that disagree would compare nothing.
        """
        m, pc, M, D = self.model, self.pc, self.pin_model, self.pin_data
        q, qd, qdd, pq, pv, pa = self.q, self.qd, self.qdd, self.PQ[0], self.PV[0], self.PA[0]
        torque = m.selection.T  # moving-joint torques -> per variable

        def cols(x):
            return np.asarray(x)[pc.moving_cols]

        pairs = [
            (kinematics.forward_kinematics(m, q).tip, pc.pose(q, m.tip_link)),
            (kinematics.jacobian(m, q, m.tip_link, m.base_link), pc.jacobian(q, m.tip_link)),
            (kinematics.jacobian(m, q, m.tip_link, m.tip_link), pc.jacobian_local(q, m.tip_link)),
            (dynamics.rnea(m, q, qd, qdd), torque @ cols(pin.rnea(M, D, pq, pv, pa))),
            (dynamics.gravity_term(m, q), torque @ cols(pin.computeGeneralizedGravity(M, D, pq))),
            (dynamics.mass_matrix(m, q), torque @ pin.crba(M, D, pq)[np.ix_(
                pc.moving_cols, pc.moving_cols)] @ m.selection),
        ]
        return max(float(np.max(np.abs(ours - ref) / (1.0 + np.abs(ref)))) for ours, ref in pairs)

    def batch_figures(self, N):
        """Return [(figure, ours() on N states, Pinocchio's loop over the N states)]."""
        m, M, D, tip = self.model, self.pin_model, self.pin_data, self.tip
        Q, QD, QDD = self.Q[:N], self.QD[:N], self.QDD[:N]
        PQ, PV, PA = self.PQ[:N], self.PV[:N], self.PA[:N]

        def pin_fk():
            for x in PQ:
                pin.framesForwardKinematics(M, D, x)

        def pin_jacobian():
            for x in PQ:
                pin.computeFrameJacobian(M, D, x, tip, pin.LOCAL_WORLD_ALIGNED)

        def pin_rnea():
            for x, v, a in zip(PQ, PV, PA):
                pin.rnea(M, D, x, v, a)

        def pin_crba():
            for x in PQ:
                pin.crba(M, D, x)

        def pin_jacobian_tool():
            for x in PQ:
                pin.computeFrameJacobian(M, D, x, tip, pin.LOCAL)

        def pin_gravity():
            for x in PQ:
                pin.computeGeneralizedGravity(M, D, x)

        return [
            ("FK", lambda: kinematics.forward_kinematics(m, Q), pin_fk),
            ("J base", lambda: kinematics.jacobian(m, Q, m.tip_link, m.base_link), pin_jacobian),
            ("J tool", lambda: kinematics.jacobian(m, Q, m.tip_link, m.tip_link),
             pin_jacobian_tool),
            ("RNEA", lambda: dynamics.rnea(m, Q, QD, QDD), pin_rnea),
            ("mass matrix", lambda: dynamics.mass_matrix(m, Q), pin_crba),
            ("gravity", lambda: dynamics.gravity_term(m, Q), pin_gravity),
        ]


ARMS = ("panda", "ur5")
FIGURES = ("FK", "J base", "J tool", "RNEA", "mass matrix", "gravity")
ONE_CALL_TARGET, ONE_CALL_MOONSHOT, BATCH_TARGET = 3.0, 2.0, 1.0


def make_cases(batch, arms_only=False):
    """Return the benchmark chains: Panda, UR5 and (unless arms_only) the random chains."""
    cases = []
    for arm in ARMS:
        xml, model = load_arm(arm)
        cases.append(Case(f"{arm} ({model.n})", xml, model, seed=1, batch=batch))
    for n in () if arms_only else SYNTHETIC:
        xml, model = random_chain(np.random.default_rng(100 + n), n, prismatic=False,
                                  fixed=False, mimic=False)
        cases.append(Case(f"random {n}", xml, model, seed=2, batch=1))
    return cases


# --- report ---------------------------------------------------------------------------------


def blas_kernel():
    """Return a description of the BLAS numpy runs (threadpoolctl, else OpenBLAS itself)."""
    try:
        from threadpoolctl import threadpool_info
        return "; ".join(f"{i.get('internal_api')} {i.get('version')} "
                         f"{i.get('architecture')} threads={i.get('num_threads')}"
                         for i in threadpool_info())
    except ImportError:
        pass
    import ctypes
    libs = glob.glob(os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs",
                                  "*openblas*"))
    for path in libs:
        lib = ctypes.CDLL(path)
        for name in ("scipy_openblas_get_config64_", "openblas_get_config64_",
                     "openblas_get_config"):
            if hasattr(lib, name):
                getattr(lib, name).restype = ctypes.c_char_p
                return getattr(lib, name)().decode() + " (threadpoolctl not installed)"
    return "unknown (threadpoolctl not installed)"


def _load():
    """Return the load averages as text (other processes on the machine skew the figures)."""
    try:
        return ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "unknown"


def machine():
    """Return one line about this machine and the software measured."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as info:
            cpu = next(line.split(":", 1)[1].strip() for line in info
                       if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return (f"{cpu}, {os.cpu_count()} cores; Python {platform.python_version()}, "
            f"numpy {np.__version__}, Pinocchio {pin.__version__}")


def identification_figure(rounds):
    """Time identify_payload on 30 s at 1 kHz of the Panda (inertia and friction); print it.

    The data: 30 s of the exciting motion of tests/identification_data.py, simulated by
    MuJoCo (made once, ~20 s, not timed). Returns the Stats of one fit.
    """
    import identification_data
    from manip_dynamics.identification import identify_payload

    _, model, tip = identification_data.arm("panda")
    samples = identification_data.excitation("panda", duration=30.0)
    estimate = identify_payload(model, tip, *samples, inertia=True, friction=True)
    stats, = compare([lambda: identify_payload(model, tip, *samples, inertia=True,
                                               friction=True)], rounds, 0.0)
    print("\n## 3. Payload identification (panda, 30 s at 1 kHz, inertia and friction)\n")
    print("| samples | equations | fit | mass error | condition number |")
    print("|---|---|---|---|---|")
    print(f"| {estimate.samples} | {estimate.message.split('; ')[-1].split()[0]} | "
          f"{fmt_stats(stats)} | "
          f"{abs(estimate.mass / identification_data.LOAD_MASS - 1.0):.2%} | "
          f"{estimate.condition_number:.3g} |", flush=True)
    return stats


def main():
    """Run both parts, print the tables and one line per target."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer blocks (a rough look)")
    parser.add_argument("--arms", action="store_true",
                        help="only the Panda and the UR5: no random chains, no identification")
    parser.add_argument("--keep-openblas-env", action="store_true",
                        help="do not drop OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE")
    args = parser.parse_args()
    rounds, block_time = (9, 0.002) if args.quick else (61, 0.005)
    batch_rounds = 5 if args.quick else 15
    started = time.perf_counter()

    print("# Library benchmark: manip_dynamics vs Pinocchio (same process)\n")
    print(f"machine: {machine()}")
    print(f"BLAS: {blas_kernel()}")
    unset = os.environ.get("BENCH_UNSET_OPENBLAS")
    print(f"load average (1, 5, 15 min): {_load()} at the start")
    print(f"OpenBLAS overrides: {'unset for this run: ' + unset if unset else 'none set'}")
    print(f"timing: median per call (p10–p90) over {rounds} alternating blocks of "
          f"~{block_time * 1e3:g} ms, gc off in blocks; ratio = ours / Pinocchio\n")

    cases = make_cases(batch=max(BATCHES), arms_only=args.arms)
    for case in cases:
        error = case.check()
        if error > 1e-8:
            raise SystemExit(f"{case.label}: ours and Pinocchio differ (relative {error:.3g}); "
                             f"the benchmark would compare different things")
    print("checked: every figure agrees with Pinocchio at one state on every chain "
          "(|ours - theirs| <= 1e-8 (1 + |theirs|))\n")

    print("## 1. One state per call\n")
    print(f"| chain | figure | ours | Pinocchio | ratio | target ≤ {ONE_CALL_TARGET:g}x |")
    print("|---|---|---|---|---|---|")
    arms = cases[:len(ARMS)]
    single = {}
    for case in cases:
        for figure, ours, ref in case.figures():
            mine, theirs = compare([ours, ref], rounds, block_time)
            single[case.label, figure] = (mine, theirs)
            ratio = mine.median / theirs.median
            target = _verdict(ratio <= ONE_CALL_TARGET).lower() if case in arms else ""
            print(f"| {case.label} | {figure} | {fmt_stats(mine)} | {fmt_stats(theirs)} | "
                  f"{ratio:.1f}x | {target} |", flush=True)

    scaling = None
    if not args.arms:
        # The scaling target compares two chains: measure them side by side, alternating.
        by_label = {case.label: case for case in cases}
        rnea = [dict((f, (ours, ref)) for f, ours, ref in by_label[f"random {n}"].figures())[
            "RNEA"] for n in (7, 30)]
        scaling = compare([rnea[0][0], rnea[1][0], rnea[0][1], rnea[1][1]], rounds, block_time)

    print("\n## 2. Batched: time per state\n")
    print(f"| chain | figure | N | ours per state | Pinocchio loop per state | ratio | "
          f"target ≤ {BATCH_TARGET:g}x at N = {max(BATCHES)} |")
    print("|---|---|---|---|---|---|---|")
    batched = {}
    for case in arms:
        for N in BATCHES:
            for figure, ours, ref in case.batch_figures(N):
                reps = rounds if N <= 100 else batch_rounds
                budget = block_time if N <= 100 else 0.0
                mine, theirs = compare([ours, ref], reps, budget, per=N)
                batched[case.label, figure, N] = (mine, theirs)
                ratio = mine.median / theirs.median
                target = _verdict(ratio <= BATCH_TARGET).lower() if N == max(BATCHES) else ""
                print(f"| {case.label} | {figure} | {N} | {fmt_stats(mine)} | "
                      f"{fmt_stats(theirs)} | {ratio:.2f}x | {target} |", flush=True)

    identification = None if args.arms else identification_figure(3 if args.quick else 11)

    print("\n## Targets\n")
    summarize(single, batched, scaling, [case.label for case in arms])
    if identification is not None:
        print(f"- {_verdict(identification.median < 0.1)}: payload identification of 30 s at "
              f"1 kHz (panda, inertia and friction) under 100 ms: "
              f"{fmt_time(identification.median)}")
    print(f"\n(library benchmark took {time.perf_counter() - started:.0f} s; load average "
          f"{_load()} at the end: other work on this machine inflates and spreads the figures)")


def _verdict(ok):
    return "MET" if ok else "MISSED"


def summarize(single, batched, scaling, arms):
    """Print one MET/MISSED line per library target of the issue, with its numbers.

    ``scaling`` is None when the random chains were not measured (--arms).
    """
    for label in arms:
        ratios = {f: single[label, f][0].median / single[label, f][1].median for f in FIGURES}
        detail = ", ".join(f"{f} {fmt_time(single[label, f][0].median)} vs "
                           f"{fmt_time(single[label, f][1].median)} = {r:.1f}x"
                           for f, r in ratios.items())
        for limit, what in ((ONE_CALL_TARGET, "target"), (ONE_CALL_MOONSHOT, "moonshot")):
            print(f"- {_verdict(all(r <= limit for r in ratios.values()))}: one call on {label} "
                  f"within {limit:g}x of Pinocchio for all six ({what}): {detail}")
    if ("random 7", "RNEA") in single:  # the earlier target, on a random 7-joint chain
        ratios = {f: single["random 7", f][0].median / single["random 7", f][1].median
                  for f in ("J base", "J tool", "RNEA")}
        detail = ", ".join(f"{f} {r:.1f}x" for f, r in ratios.items())
        print(f"- {_verdict(all(r <= ONE_CALL_TARGET for r in ratios.values()))}: one call on "
              f"the 7-joint random chain within {ONE_CALL_TARGET:g}x of Pinocchio for the "
              f"Jacobian and RNEA: {detail}")
    N = max(BATCHES)
    for label in arms:
        ratios = {f: batched[label, f, N][0].median / batched[label, f, N][1].median
                  for f in FIGURES}
        detail = ", ".join(f"{f} {fmt_time(batched[label, f, N][0].median)} vs "
                           f"{fmt_time(batched[label, f, N][1].median)} = {r:.2f}x"
                           for f, r in ratios.items())
        print(f"- {_verdict(all(r <= BATCH_TARGET for r in ratios.values()))}: batched N = {N} "
              f"at or below Pinocchio's time per call in a loop ({label}, per state): {detail}")
    if scaling is None:
        return
    t7, t30, pin7, pin30 = (stats.median for stats in scaling)
    print(f"- {_verdict(t30 <= 5.0 * t7)}: RNEA on 30 joints at most 5x its time on 7 (random "
          f"chains, measured side by side): {fmt_time(t30)} vs {fmt_time(t7)} = {t30 / t7:.1f}x "
          f"(Pinocchio: {fmt_time(pin30)} vs {fmt_time(pin7)} = {pin30 / pin7:.1f}x)")


if __name__ == "__main__":
    main()
