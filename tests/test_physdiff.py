"""PhysDiff sampling: schedules, the projection hook, end to end with the shipped policy, outputs."""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
import torch

from warp_physdiff.body.spec import default_body
from warp_physdiff.imitation.projector import PhysicsProjector, ProjectionResult
from warp_physdiff.motion.motion import load_motions
from warp_physdiff.physdiff import (PhysDiffConfig, PhysDiffSampler, ProjectionSchedule, metrics_table,
                                    save_result)

from conftest import REPO


def _demo():
    spec = importlib.util.spec_from_file_location("physdiff_demo", REPO / "examples" / "demo.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["physdiff_demo"] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def demo():
    return _demo()


@pytest.fixture(scope="module")
def projector():
    return PhysicsProjector()  # the shipped policy


# ----------------------------------------------------------------------------- schedules
@pytest.mark.parametrize("text, steps", [
    ("end4", [46, 47, 48, 49]),
    ("End 4", [46, 47, 48, 49]),
    ("end4space1", [46, 47, 48, 49]),
    ("end4space2", [43, 45, 47, 49]),
    ("end4space3", [40, 43, 46, 49]),
    ("end1", [49]),
    ("uniform4", [12, 24, 37, 49]),
    ("uniform2", [24, 49]),
    ("start2end2", [0, 1, 48, 49]),
    ("start1end0", [0]),
    ("steps:3,10,49", [3, 10, 49]),
    ("10,3", [3, 10]),
    ("none", []),
    ("post3", []),
])
def test_schedule_steps_of_50(text, steps):
    assert ProjectionSchedule.parse(text).hook_steps(50) == steps


def test_schedule_sweep_and_names():
    # the projection-count sweep removes projections from the earliest steps first
    assert ProjectionSchedule.parse("end50").hook_steps(50) == list(range(50))
    assert ProjectionSchedule.parse("end8").hook_steps(50) == list(range(42, 50))
    assert ProjectionSchedule.parse("end4").hook_steps(10) == [6, 7, 8, 9]
    assert ProjectionSchedule.parse("post3").post_repeats == 3
    assert ProjectionSchedule.parse("post").post_repeats == 1
    assert ProjectionSchedule.parse("end4").post_repeats == 0
    assert ProjectionSchedule.parse([5, 7]).steps == (5, 7)
    for name in ("none", "end4", "end4space2", "uniform4", "start2end2", "post3", "steps:3,10"):
        assert ProjectionSchedule.parse(name).name == name
        assert ProjectionSchedule.parse(ProjectionSchedule.parse(name).name) == ProjectionSchedule.parse(name)


@pytest.mark.parametrize("text", ["", "end", "end0", "uniform0", "start0end0", "middle4", "end4space0", "steps:", "4.5"])
def test_schedule_bad_names(text):
    with pytest.raises(ValueError, match="(?i)schedule"):
        ProjectionSchedule.parse(text).hook_steps(50)


@pytest.mark.parametrize("text", ["end51", "end4space20", "steps:50", "uniform60", "start30end30", "3,3"])
def test_schedule_past_the_steps(text):
    with pytest.raises(ValueError, match="(?i)schedule"):
        ProjectionSchedule.parse(text).hook_steps(50)


# ----------------------------------------------------------------------------- the hook
class FakeProjector:
    """Returns the input motions unchanged; records the calls; fails the samples in ``fail``."""

    def __init__(self, fail=()):
        self.body = default_body()
        self.calls = 0
        self.fail = set(fail)

    def project_with_info(self, motions):
        self.calls += 1
        ok = np.array([i not in self.fail for i in range(len(motions))])
        return ProjectionResult(list(motions), ok, [[3] if i in self.fail else [] for i in range(len(motions))],
                                np.zeros(len(motions)))


def _record_hook_steps(gen):
    """Wrap ``gen.generate`` so that the step indices the loop hands to the x0 hook are recorded."""
    seen = []
    orig = gen.generate

    def generate(*a, x0_hook=None, **kw):
        if x0_hook is not None:
            inner = x0_hook

            def x0_hook(x0, i, t):
                seen.append(i)
                return inner(x0, i, t)
        return orig(*a, x0_hook=x0_hook, **kw)

    gen.generate = generate
    return seen


@pytest.mark.parametrize("schedule, expected", [
    ("end3", [7, 8, 9]), ("end2space3", [6, 9]), ("uniform2", [4, 9]), ("start1end1", [0, 9]),
    ("steps:2,5", [2, 5]), ("none", []), ("post2", []),
])
def test_hook_runs_exactly_at_the_scheduled_steps(demo, schedule, expected):
    gen = demo.untrained_generator()
    seen = _record_hook_steps(gen)
    fake = FakeProjector()
    s = PhysDiffSampler(gen, fake, PhysDiffConfig(schedule=schedule, num_inference_steps=10, progress=False))
    res = s.sample(actions=["stand", "stand"], seconds=1.0)
    assert seen == expected
    post = ProjectionSchedule.parse(schedule).post_repeats
    assert fake.calls == len(expected) + post == res.projections
    assert res.hook_steps == expected
    # simulated output exactly when the final step was projected or after post-processing
    assert res.simulated == (bool(expected and expected[-1] == 9) or post > 0)
    assert len(res.motions) == 2 and all(m.num_frames == 20 and m.fps == 20 for m in res.motions)
    assert all(f.shape == (20, 263) for f in res.features)


def test_failed_projection_is_reported(demo):
    gen = demo.untrained_generator()
    s = PhysDiffSampler(gen, FakeProjector(fail={1}), PhysDiffConfig(schedule="end2", num_inference_steps=6, progress=False))
    res = s.sample(actions=["stand"] * 3, seconds=1.0)
    assert res.success.tolist() == [True, False, True]
    assert res.final_success.tolist() == [True, False, True]
    assert res.failed_frames[1] == [3]
    assert [m.meta["physics_success"] for m in res.motions] == [True, False, True]
    table = metrics_table(res).splitlines()
    assert "FAILED" in table[3] and "FAILED" not in table[2] and "FAILED" not in table[4]


def test_bad_requests(demo):
    s = PhysDiffSampler(demo.untrained_generator(), FakeProjector(), PhysDiffConfig(num_inference_steps=4, progress=False))
    with pytest.raises(ValueError, match="actions: unknown action"):
        s.sample(actions=["fly"], seconds=1.0)
    with pytest.raises(ValueError, match=r"seconds\[0\]: expected a length > 0"):
        s.sample(actions=["stand"], seconds=0.0)
    with pytest.raises(ValueError, match=r"seconds\[0\]: expected at most 3 s"):
        s.sample(actions=["stand"], seconds=3.5)
    with pytest.raises(ValueError, match="texts: this denoiser was trained without text"):
        s.sample(texts=["a person walks"], seconds=1.0)
    with pytest.raises(ValueError, match="(?i)schedule"):
        s.sample(actions=["stand"], seconds=1.0, schedule="end5")  # 4 steps only
    with pytest.raises(ValueError, match="PhysDiffConfig.method"):
        PhysDiffConfig(method="euler")


# ----------------------------------------------------------------------------- end to end
def test_end_to_end_with_the_shipped_policy(demo, projector, tmp_path):
    gen = demo.untrained_generator()
    kin = PhysDiffSampler(gen, projector, PhysDiffConfig(schedule="none", num_inference_steps=6, progress=False))
    phys = PhysDiffSampler(gen, projector, PhysDiffConfig(schedule="end2", num_inference_steps=6, progress=False))
    rk = kin.sample(actions=["stand"] * 2, seconds=1.5, seed=3)
    rp = phys.sample(actions=["stand"] * 2, seconds=1.5, seed=3)
    assert rk.success is None and not rk.simulated
    assert rp.simulated and rp.projections == 2 and rp.hook_steps == [4, 5]
    assert rp.success.shape == (2,) and rp.final_success.shape == (2,)
    for m in rp.motions:
        assert m.num_frames == 30 and m.fps == 20.0
        assert np.allclose(m.offsets, projector.body.offsets)
        assert np.isfinite(m.joints).all()
    # the simulated motion is not the kinematic one, and stands on the ground
    assert not np.allclose(rk.motions[0].joints, rp.motions[0].joints, atol=1e-3)
    assert np.all(rp.metrics.penetrate < 5.0) and np.all(rp.metrics.floating < 10.0)
    assert np.isfinite(rp.metrics.phys_err).all() and np.isfinite(rk.metrics.phys_err).all()
    # outputs: the Motion batch format, USD and GIFs
    files = save_result(rp, tmp_path / "s.usda", tmp_path / "s.npz", tmp_path / "s.gif", body=projector.body)
    assert (tmp_path / "s.usda").is_file() and [p.name for p in files["gif"]] == ["s_00.gif", "s_01.gif"]
    with np.load(tmp_path / "s.npz") as z:
        assert z["joints"].shape == (2, 30, 24, 3)
        assert z["phys_err"].shape == (2,) and z["physics_success"].dtype == bool
        np.testing.assert_allclose(z["phys_err"], rp.metrics.phys_err)
    back = load_motions(tmp_path / "s.npz")
    np.testing.assert_allclose(back[1].joints, rp.motions[1].joints, atol=1e-4)


def test_post_processing_projects_the_final_sample(demo, projector):
    gen = demo.untrained_generator()
    s = PhysDiffSampler(gen, projector, PhysDiffConfig(schedule="post1", num_inference_steps=4, progress=False))
    r = s.sample(actions=["stand"], seconds=1.0, seed=1)
    kin = PhysDiffSampler(gen, projector, PhysDiffConfig(schedule="none", num_inference_steps=4, progress=False))
    rk = kin.sample(actions=["stand"], seconds=1.0, seed=1)
    assert r.simulated and r.projections == 1 and r.hook_steps == []
    # the same noise gives the same kinematic sample; the projection then changes it
    assert not np.allclose(r.motions[0].joints, rk.motions[0].joints, atol=1e-3)
    d = np.linalg.norm(r.motions[0].joints - rk.motions[0].joints, axis=-1).mean()
    assert d < 0.2  # tracked, not lost


def test_demo_test_mode(demo, tmp_path, capsys):
    assert demo.main(["--test", "--out-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| kinematic |" in out and "| physdiff |" in out
    for name in ("kinematic", "physdiff"):
        for ext in ("usda", "npz", "gif"):
            assert (tmp_path / f"{name}.{ext}").is_file()
    with np.load(tmp_path / "physdiff.npz") as z:
        assert z["joints"].shape == (1, 20, 24, 3) and bool(z["simulated"][0])
