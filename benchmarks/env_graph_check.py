"""Check the one-CUDA-graph ImitationEnv step against the eager step, and time both.

Usage (the package importable, e.g. from PYTHONPATH; needs only torch, numpy, scipy, tqdm,
tensorboard and warp)::

    python3 -P benchmarks/env_graph_check.py                      # cuda:0, 1024 and 8192 envs
    python3 -P benchmarks/env_graph_check.py --num-envs 1024 --steps 50
    python3 -P benchmarks/env_graph_check.py --observation-kernel   # both envs with the one-launch observation

Two envs on the same synthetic references (:func:`env_throughput.synthetic_motions`) start from
the same reset, one with ``ImitationEnvConfig.cuda_graph_step`` and one without, and take the
same random actions for ``--compare-steps`` steps (6-step episodes and a 0.1 m termination
bound, so envs truncate, terminate and are reset inside the step; both are ``reset()`` eagerly
halfway). It prints the largest differences of observations, rewards, final observations, joint
errors, the logged means and the simulated ``q``, whether the flags and counters are equal, then
the throughput of both steps (``env_throughput.measure``) at each ``--num-envs``; with
``--observation-kernel`` all of it with ``ImitationEnvConfig.observation_kernel``.

Why a second, teacher-forced comparison. The humanoid under random actions and ground contact
is chaotic at float32 precision: changing every coordinate of ``q`` by one unit in the last place
(a relative 2^-23) changes the observations after ONE control step by up to ~1e-2 and ``q`` by
up to ~3e-5 (measured on CPU). Torch's reductions may round differently inside a graph capture
than outside (their kernels depend on the tensors' alignment), so the free-running comparison
can drift apart far above 1e-5 with nothing wrong. The teacher-forced comparison loads the eager
env's state into the graphed env before every step (``load_state_dict``; both then start the step
bitwise equal) and compares one step at a time, next to the same step of a third, eager env
loaded with that state perturbed by one ulp: the *rounding envelope*. A real graph defect (a
stale input, a lost counter, a missed reset) gives differences far outside it. Exit code 1 when
a teacher-forced difference exceeds ``max(--tolerance, envelope)`` or a flag differs (either
comparison), or the free-running one exceeds ``--tolerance`` while ``--strict``; 2 without CUDA.
``--device cpu`` runs the comparison where the option is ignored (a dry run of this script).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import torch
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parent))  # env_throughput, also under python -P

from env_throughput import measure, row, synthetic_motions  # noqa: E402

from warp_physdiff.imitation.env import ACT_DIM, ImitationEnv, ImitationEnvConfig  # noqa: E402
from warp_physdiff.imitation.library import MotionLibrary  # noqa: E402
from warp_physdiff.imitation.training import torch_device  # noqa: E402


def _max_diff(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a.to(torch.float64) - b.to(torch.float64)).abs().max())


KEYS = ("obs", "reward", "final_obs", "joint_error", "log", "q")
"""The compared quantities (largest absolute differences)."""


def ulp_perturbed(state: dict, gen: torch.Generator) -> dict:
    """A copy of an env ``state_dict`` with every ``q`` coordinate moved by one float32 ulp
    (relative 2^-23, random sign): the smallest change of the state there is."""
    q = state["q"]
    sign = torch.randint(0, 2, q.shape, generator=gen, device=q.device).to(q.dtype) * 2 - 1
    return {**state, "q": q * (1 + sign * 2.0 ** -23)}


def compare_graphed_eager(device: str, num_envs: int = 64, steps: int = 20, seed: int = 0,
                          action_std: float = 0.5, observation_kernel: bool = False,
                          teacher_forced: bool = False) -> dict:
    """Run an eager and a graphed env side by side from the same reset for ``steps`` steps
    (``observation_kernel``: both with ``ImitationEnvConfig.observation_kernel``).

    ``teacher_forced``: before every step the graphed env is loaded with the eager env's state,
    so each difference is that of one step from bitwise-equal states; a third, eager env loaded
    with the same state moved by one ulp (:func:`ulp_perturbed`) gives ``envelope``, the same
    differences for the smallest perturbation of the state (see the module docstring).

    Returns the largest absolute differences (``obs``, ``reward``, ``final_obs``,
    ``joint_error``, ``log``, ``q`` at the end), ``flags_and_counters_equal`` (terminated,
    truncated, nonfinite, clip, frame at every step; the env counters at the end),
    ``num_graphs`` (graphs the graphed env captured), ``static_outputs`` (its observations
    came in one tensor every step), ``ended`` and ``terminated`` (env-steps that ended / failed);
    with ``teacher_forced`` also ``envelope`` (a dict with the same difference keys).
    """
    tdev = torch_device(device)
    lib = MotionLibrary(synthetic_motions(), device=tdev)
    cfg = ImitationEnvConfig(seed=7, episode_frames=6, termination_distance=0.1, observation_kernel=observation_kernel,
                             cuda_graph_step=False)
    eager = ImitationEnv(lib, num_envs, cfg, device=device)
    graphed = ImitationEnv(lib, num_envs, dataclasses.replace(cfg, cuda_graph_step=True), device=device)
    probe = ImitationEnv(lib, num_envs, cfg, device=device) if teacher_forced else None
    gen = torch.Generator(device=tdev).manual_seed(seed)
    diff = dict.fromkeys(KEYS, 0.0)
    envelope = dict.fromkeys(KEYS, 0.0)
    equal, ended, terminated, ptrs = True, 0, 0, set()
    first = [eager.reset(), graphed.reset()]
    diff["obs"] = _max_diff(*first)
    if probe is not None:
        probe.reset()
    for t in range(steps):
        if t == steps // 2:
            diff["obs"] = max(diff["obs"], _max_diff(eager.reset(), graphed.reset()))
        action = action_std * torch.randn(num_envs, ACT_DIM, generator=gen, device=tdev)
        if probe is not None:
            state = eager.state_dict()
            graphed.load_state_dict(state)
            probe.load_state_dict(ulp_perturbed(state, gen))
        oe, re, te, ue, ie = eager.step(action)
        og, rg, tg, ug, ig = graphed.step(action)
        ptrs.add(og.data_ptr())
        _accumulate(diff, (oe, re, ie), (og, rg, ig))
        if probe is not None:
            op, rp, _, _, ip = probe.step(action)
            _accumulate(envelope, (oe, re, ie), (op, rp, ip))
            envelope["q"] = max(envelope["q"], _max_diff(eager.state.torch().q, probe.state.torch().q))
            diff["q"] = max(diff["q"], _max_diff(eager.state.torch().q, graphed.state.torch().q))
        for k in ("nonfinite", "clip", "frame"):
            equal &= bool(torch.equal(ie[k], ig[k]))
        equal &= bool(torch.equal(te, tg)) and bool(torch.equal(ue, ug))
        ended += int((te | ue).sum())
        terminated += int(te.sum())
    for k in ("clip", "frame", "episode_step", "episode_count"):
        equal &= bool(torch.equal(getattr(eager, k), getattr(graphed, k)))
    diff["q"] = max(diff["q"], _max_diff(eager.state.torch().q, graphed.state.torch().q))
    g = graphed._graphed
    diff.update(flags_and_counters_equal=equal, num_graphs=g.num_graphs if g is not None else 0,
                static_outputs=len(ptrs) == 1, ended=ended, terminated=terminated)
    if probe is not None:
        diff["envelope"] = envelope
    return diff


def _accumulate(diff: dict, ref: tuple, other: tuple) -> None:
    """Fold one step's largest differences of (obs, reward, info) into ``diff`` (in place)."""
    (oa, ra, ia), (ob, rb, ib) = ref, other
    diff["obs"] = max(diff["obs"], _max_diff(oa, ob))
    diff["reward"] = max(diff["reward"], _max_diff(ra, rb))
    diff["final_obs"] = max(diff["final_obs"], _max_diff(ia["final_obs"], ib["final_obs"]))
    diff["joint_error"] = max(diff["joint_error"], _max_diff(ia["joint_error"], ib["joint_error"]))
    diff["log"] = max([diff["log"]] + [_max_diff(v, ib["log"][k]) for k, v in ia["log"].items()])


def within_envelope(diff: dict, tolerance: float) -> bool:
    """Whether every teacher-forced difference is at most ``max(tolerance, envelope)``."""
    return all(diff[k] <= max(tolerance, diff["envelope"][k]) for k in KEYS)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda:0", help="Warp device (default cuda:0)")
    p.add_argument("--num-envs", type=int, nargs="*", default=[1024, 8192], help="env counts timed (default 1024 8192)")
    p.add_argument("--compare-envs", type=int, default=256, help="envs of the eager/graphed comparison")
    p.add_argument("--compare-steps", type=int, default=20, help="steps of the comparison")
    p.add_argument("--steps", type=int, default=100, help="timed steps per measurement")
    p.add_argument("--warmup", type=int, default=5, help="untimed steps first")
    p.add_argument("--tolerance", type=float, default=1e-5, help="largest allowed absolute difference")
    p.add_argument("--observation-kernel", action="store_true",
                   help="both envs (and the timed ones) with ImitationEnvConfig.observation_kernel")
    p.add_argument("--strict", action="store_true",
                   help="also hold the free-running comparison to --tolerance (expect rounding drift on CUDA)")
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    a = p.parse_args()
    wp.init()
    if a.device.startswith("cuda") and not wp.is_cuda_available():
        print("env_graph_check: no CUDA device (the graphed step is CUDA only)", file=sys.stderr)
        return 2
    cuda = a.device.startswith("cuda")
    ok = True
    compared = {}
    for teacher in (False, True):
        diff = compare_graphed_eager(a.device, a.compare_envs, a.compare_steps, observation_kernel=a.observation_kernel,
                                     teacher_forced=teacher)
        compared["teacher_forced" if teacher else "free_running"] = diff
        how = "teacher-forced (one step from equal states; envelope: the same step from a 1-ulp change)" if teacher \
            else "free-running"
        print(f"{a.device}: {a.compare_envs} envs, {a.compare_steps} steps, graphed vs eager, {how}:")
        for k in KEYS:
            env_k = f"   envelope {diff['envelope'][k]:.3g}" if teacher else ""
            print(f"  max |diff| {k:12s} {diff[k]:.3g}{env_k}")
        print(f"  flags and counters equal: {diff['flags_and_counters_equal']}; graphs captured: {diff['num_graphs']}; "
              f"static outputs: {diff['static_outputs']}; env-steps ended {diff['ended']}, terminated {diff['terminated']}")
        ok &= diff["flags_and_counters_equal"]
        if teacher:
            ok &= within_envelope(diff, a.tolerance)
        elif a.strict:
            ok &= all(diff[k] <= a.tolerance for k in KEYS)
        if cuda:
            ok &= diff["num_graphs"] == 2 and diff["static_outputs"]
    results = {"compare": compared, "throughput": []}
    for n in a.num_envs:
        for graph in ([False, True] if cuda else [False]):
            r = measure(a.device, n, a.steps, a.warmup, None, False, graph, a.observation_kernel)
            results["throughput"].append(r)
            print(row(r), flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f, indent=1)
    print("OK" if ok else f"MISMATCH (tolerance {a.tolerance}, or outside the rounding envelope)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
