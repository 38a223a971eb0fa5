"""One CUDA graph for the whole :meth:`ImitationEnv.step` (``ImitationEnvConfig.cuda_graph_step``).

Mechanism
---------
``torch.cuda.CUDAGraph`` captures the step, with Warp launching on torch's capture stream
(``wp.ScopedStream(wp.stream_from_torch(capture_stream), sync_enter=False, sync_exit=False)``:
no event crosses the capture boundary). Torch owns the capture, so torch's caching allocator
serves the step's temporaries from the graph's private memory pool and they keep their addresses
from replay to replay. The simulator is stepped with ``Simulator.step(..., graph=False)``: its own
substep graph (``SimConfig.cuda_graph``) cannot be nested in, or launched inside, the outer
capture, so the same kernels are captured one by one into the outer graph instead.

What one replay does: read the static action buffer, write the PD targets and the root wrench,
run the simulator's ``2 substeps`` integration steps, compute reward, termination and truncation,
reset the envs that ended (counter-based episode draws, :meth:`MotionLibrary.sample_starts`:
device tensors only, so a replay draws what an eager step would), compute the observations, and
copy every output into static output tensors.

Python-side state and how it is kept consistent
-----------------------------------------------
* The env's double-buffered simulator states swap every step, so there are two graphs, one per
  buffer order (keyed by the current state object), captured on first use and replayed
  alternately; they share one memory pool (they never run at the same time, and nothing inside
  the pool outlives a replay: outputs are copied into tensors allocated outside it).
* The per-env counters ``clip``, ``frame``, ``episode_step`` and ``episode_count`` (int64 device
  tensors, never Python ints) are rebound by the eager step; here they live in fixed
  "persistent" tensors that each replay reads and overwrites in place. Eager code that rebinds
  them between steps (``reset``, ``reset_to``, ``reset_envs``, ``load_state_dict``) is picked up
  before the next replay by a device copy into the persistent tensors (no host sync).
* The first graphed call is the warm-up torch's CUDA-graph rules ask for: it runs the step
  eagerly (on a side stream, Warp on the same stream), which loads the Warp modules and makes
  torch's lazy allocations, and returns its result in the static output tensors. Graphs are
  captured from the second call on (capture itself runs nothing; the replay that follows it
  does the step).

Outputs
-------
``step`` returns the *same* tensors every call (``obs``, ``reward``, ``terminated``,
``truncated`` and those of ``info``, including ``info["log"]``), overwritten in place by the next
``step``. A caller that keeps any of them across steps must ``clone()`` them (copying them into
preallocated storage, ``storage[t] = reward``, is a copy too).
"""

from __future__ import annotations

import gc
from typing import Any, Callable

import torch
import warp as wp

__all__ = ["EnvGraphs", "GraphedStep", "PERSISTENT_FIELDS", "STEP_REBINDS", "rebound_attributes"]

PERSISTENT_FIELDS = ("clip", "frame", "episode_step", "episode_count")
"""The env's per-env counters (int64 ``[B]`` device tensors) that a graphed step updates in place."""
STEP_REBINDS = frozenset(PERSISTENT_FIELDS) | {"_states"}
"""Every env attribute the eager step rebinds: the counters and the simulator buffer order."""


def attribute_snapshot(obj) -> dict[str, Any]:
    """``obj``'s attributes as they are now (the objects themselves, held so that their ids are
    not reused by new objects while the snapshot lives)."""
    return dict(vars(obj))


def rebound_attributes(env, before: dict[str, Any]) -> set[str]:
    """Names of ``env``'s attributes that are not the objects of ``before`` (:func:`attribute_snapshot`)."""
    missing = object()
    return {k for k, v in vars(env).items() if before.get(k, missing) is not v}


def _clone(tree: Any) -> Any:
    if isinstance(tree, torch.Tensor):
        return tree.detach().clone()
    if isinstance(tree, dict):
        return {k: _clone(v) for k, v in tree.items()}
    if isinstance(tree, tuple):
        return tuple(_clone(v) for v in tree)
    raise ValueError(f"step output: expected tensors, dicts and tuples, got {type(tree).__name__}")


def _copy(dst: Any, src: Any) -> None:
    if isinstance(dst, torch.Tensor):
        dst.copy_(src)
    elif isinstance(dst, dict):
        if set(dst) != set(src):
            raise ValueError(f"step output: expected the keys {sorted(dst)}, got {sorted(src)}")
        for k in dst:
            _copy(dst[k], src[k])
    else:
        for d, s in zip(dst, src, strict=True):
            _copy(d, s)


class EnvGraphs:
    """CUDA graphs of one step-like callable of an env, one per simulator buffer order (the
    mechanism of the module docstring, shared by :class:`GraphedStep` and the projection's
    graphed control step, :class:`~warp_physdiff.imitation.tracking.TrackingLoop`).

    The callable ``fn()`` takes no arguments: it reads its inputs from static tensors (allocated
    outside the graph pool, updated in place by the caller) and the env's persistent counters, and
    may rebind only :data:`STEP_REBINDS` of the env. :meth:`warm_up` runs it once eagerly on a side
    stream; :meth:`replay` captures it on first use per buffer order (running ``finish(out)``
    inside the capture, where the outputs are copied into static tensors) and replays it.

    Args:
        env: the env (on CUDA).
        option: the config field that turns graphing on (named in a failed capture's message).
    """

    def __init__(self, env, option: str) -> None:
        if env.device.type != "cuda":
            raise ValueError(f"env: expected an env on a CUDA device, got {env.device}")
        self.env = env
        self.device = env.device
        self.option = option
        self._stream: torch.cuda.Stream | None = None
        self._wp_stream = None
        self._pool = None
        self._graphs: dict[int, tuple] = {}
        self._persist: dict[str, torch.Tensor] | None = None

    @property
    def num_graphs(self) -> int:
        """Graphs captured so far (0, 1 or 2: one per simulator buffer order)."""
        return len(self._graphs)

    @property
    def warm(self) -> bool:
        """Whether :meth:`warm_up` has run."""
        return self._persist is not None

    def warm_up(self, fn: Callable[[], Any]) -> Any:
        """Run ``fn()`` eagerly on a side stream (Warp on the same stream; module loading and
        torch's lazy allocations happen here) and make the env's counters persistent tensors."""
        env, dev = self.env, self.device
        current = torch.cuda.current_stream(dev)
        side = torch.cuda.Stream(device=dev)
        side.wait_stream(current)
        with torch.no_grad(), torch.cuda.stream(side), \
                wp.ScopedStream(wp.stream_from_torch(side), sync_enter=True, sync_exit=True):
            out = fn()
        current.wait_stream(side)
        # persistent counters, allocated on the caller's stream outside any graph pool
        self._persist = {k: getattr(env, k).clone() for k in PERSISTENT_FIELDS}
        for k, t in self._persist.items():
            setattr(env, k, t)
        self._stream = side
        self._wp_stream = wp.stream_from_torch(side)
        self._pool = torch.cuda.graph_pool_handle()
        return out

    def replay(self, fn: Callable[[], Any], finish: Callable[[Any], None]) -> None:
        """One replay of ``fn`` for the current buffer order (captured first if new); afterwards
        the env's buffer order is the one ``fn`` left (as an eager call would)."""
        if not self.warm:
            raise ValueError("EnvGraphs.replay: expected warm_up() to have run first")
        self._bind_persistent()
        entry = self._graphs.get(id(self.env._states[0]))
        if entry is None:
            entry = self._capture(fn, finish)
        entry[0].replay()
        self.env._states = list(entry[2])

    def _bind_persistent(self) -> None:
        """Make the env's counters the persistent tensors again (device copies, no host sync)."""
        env = self.env
        for k, t in self._persist.items():
            cur = getattr(env, k)
            if cur is not t:
                t.copy_(cur)
                setattr(env, k, t)

    def _capture(self, fn: Callable[[], Any], finish: Callable[[Any], None]) -> tuple:
        env = self.env
        states = list(env._states)
        before = attribute_snapshot(env)
        g = torch.cuda.CUDAGraph()
        gc_was_on = gc.isenabled()
        gc.disable()  # no Warp array of earlier garbage freed on the capture stream (torch.cuda.graph collects first)
        try:
            with torch.no_grad(), torch.cuda.device(self.device), \
                    torch.cuda.graph(g, pool=self._pool, stream=self._stream):
                with wp.ScopedStream(self._wp_stream, sync_enter=False, sync_exit=False):
                    out = fn()
                extra = rebound_attributes(env, before) - STEP_REBINDS
                if extra:  # state the replays would not carry from step to step
                    raise RuntimeError(f"graphed step: the step rebinds env attributes {sorted(extra)} that "
                                       f"the graphs do not keep (PERSISTENT_FIELDS)")
                after = list(env._states)
                # outputs first: they may be the persistent tensors themselves (info["clip"])
                finish(out)
                for k, t in self._persist.items():
                    t.copy_(getattr(env, k))
        except Exception as exc:
            raise RuntimeError(f"{self.option}: capturing the step as a CUDA graph failed "
                               f"({type(exc).__name__}: {exc}); the eager step ({self.option.split('.')[-1]}=False) "
                               f"does not depend on it") from exc
        finally:
            if gc_was_on:
                gc.enable()
            # the capture ran nothing: put the Python-side state back as it was
            env._states = states
            for k, t in self._persist.items():
                setattr(env, k, t)
        # the graph holds the state arrays' pointers: keep the objects alive with it
        entry = (g, states, after)
        self._graphs[id(states[0])] = entry
        return entry


class GraphedStep:
    """The graphed :meth:`ImitationEnv.step` of one env on a CUDA device (see the module docstring).

    Args:
        env: the env (on CUDA); ``env._step(action, sim_graph)`` is the step that gets captured.
    """

    def __init__(self, env) -> None:
        self.env = env
        self._graphs = EnvGraphs(env, "ImitationEnvConfig.cuda_graph_step")
        self.device = env.device
        self._action: torch.Tensor | None = None
        self._out: tuple | None = None

    @property
    def num_graphs(self) -> int:
        """Graphs captured so far (0, 1 or 2: one per simulator buffer order)."""
        return self._graphs.num_graphs

    def step(self, action: torch.Tensor):
        """One step of every env; returns ``(obs, reward, terminated, truncated, info)`` as
        :meth:`ImitationEnv.step`, in static tensors overwritten by the next call."""
        env = self.env
        shape = (env.num_envs, env.act_dim)
        if not isinstance(action, torch.Tensor) or tuple(action.shape) != shape:
            got = tuple(action.shape) if isinstance(action, torch.Tensor) else type(action).__name__
            raise ValueError(f"action: expected a tensor of shape [{shape[0]}, {shape[1]}], got {got}")
        with torch.no_grad():
            if self._out is None:
                out = self._graphs.warm_up(lambda: env._step(action.to(self.device, torch.float32), sim_graph=False))
                # static tensors, allocated on the caller's stream outside any graph pool
                self._action = torch.zeros(shape, dtype=torch.float32, device=self.device)
                self._out = _clone(out)
                return self._outputs()
            self._action.copy_(action)
            self._graphs.replay(lambda: env._step(self._action, sim_graph=False), lambda out: _copy(self._out, out))
        return self._outputs()

    def _outputs(self):
        obs, reward, terminated, truncated, info = self._out
        return obs, reward, terminated, truncated, {**info, "log": dict(info["log"])}
