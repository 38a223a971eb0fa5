"""warp_physdiff: PhysDiff (physics-guided human motion diffusion) on an NVIDIA Warp SMPL humanoid.

The public API, one import path per name. Names load lazily on first use, so ``import
warp_physdiff`` stays cheap and a part (say, diffusion training) runs without the others'
dependencies (Warp, USD) installed.

Conventions everywhere: Z up, X forward, Y left; SI units; quaternions w-x-y-z; SMPL joint order
in motions (see :mod:`warp_physdiff.body.skeleton`).
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS: dict[str, str] = {}
for _module, _names in {
    "body.skeleton": ["SMPL_JOINT_NAMES"],
    "body.spec": ["BodyParams", "BodySpec", "build_body", "default_body", "scale_for_height"],
    "body.mjcf": ["to_mjcf", "from_mjcf"],
    "body.smpl_file": ["body_from_smpl", "load_smpl_model"],
    "sim": ["SimConfig", "Model", "State", "Control", "Simulator", "rollout", "RolloutResult"],
    "motion.motion": ["Motion", "save_motions", "load_motions", "forward_kinematics"],
    "motion.ops": ["resample", "resample_batch", "mirror", "loop_to_duration", "normalize_heading"],
    "motion.bvh": ["read_bvh", "write_bvh", "motion_to_bvh"],
    "motion.deepmimic": ["read_character", "read_clip"],
    "motion.retarget": ["RetargetConfig", "retarget", "retarget_bvh_file", "retarget_deepmimic_file"],
    "motion.ik": ["IKConfig", "ik_from_joints", "ik_motion"],
    "motion.dataset": ["CorpusConfig", "prepare_corpus", "load_index"],
    "motion.humanml3d": ["FeatureConfig", "FeatureStats", "joints_to_features", "motion_to_features",
                         "recover_from_ric", "features_to_joints", "features_to_motion", "build_corpus_features"],
    "imitation": ["ImitationEnv", "ImitationEnvConfig", "MotionLibrary", "RewardConfig", "PhysicsProjector",
                  "ProjectorConfig", "ProjectionResult", "train_imitation", "export_policy", "load_policy"],
    "imitation.evaluation": ["imitate", "evaluate_imitation", "ImitationEvalConfig"],
    "physdiff": ["PhysDiffSampler", "PhysDiffConfig", "ProjectionSchedule", "SampleResult"],
    "diffusion": ["MotionDenoiser", "DenoiserConfig", "Condition", "DiffusionScheduler", "SchedulerConfig",
                  "sample_loop", "ClassifierFreeGuidance", "TextEncoder", "MotionGenerator", "TrainConfig",
                  "train_denoiser", "load_denoiser"],
    "metrics.physics": ["PhysicsMetricsConfig", "PhysicsMetrics", "physics_metrics"],
    "metrics.skate_sources": ["SkateSourcesConfig", "SkateSources", "skate_sources"],
    "metrics.evaluator": ["Evaluator", "EvaluatorConfig", "train_evaluator_on_corpus"],
    "metrics.evaluation": ["ProtocolConfig", "EvaluationTable", "evaluate_tables"],
    "export.usd": ["UsdExportOptions", "export_usd"],
    "export.render": ["RenderConfig", "render_gif", "render_frame"],
}.items():
    for _name in _names:
        _EXPORTS[_name] = _module

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'warp_physdiff' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
