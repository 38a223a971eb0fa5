"""Kinematic motion diffusion: an MDM-style x0 denoiser over HumanML3D features, conditioned on text
(frozen all-MiniLM-L6-v2) and/or action labels, with classifier-free guidance, a cosine DDPM/DDIM
scheduler and a sampling loop whose x0 hook is where a physics projection plugs in.

This package knows nothing of physics.
"""

from .checkpoint import DenoiserBundle, export_weights, load_denoiser
from .data import FeatureCorpus, WindowBatcher, embed_captions, load_corpus, synthetic_corpus
from .denoiser import Condition, DenoiserConfig, MotionDenoiser, PackedLayout, lengths_to_mask
from .guidance import DEFAULT_GUIDANCE_SCALE, ClassifierFreeGuidance
from .pipeline import MotionGenerator
from .sampler import X0Hook, sample_loop
from .scheduler import DiffusionScheduler, SchedulerConfig, SchedulerOutput
from .text_encoder import TEXT_DIM, TEXT_MODEL_NAME, TextEncoder, check_texts
from .train import (TrainConfig, TrainResult, make_optimizer, make_train_step, train_denoiser, validation_batch,
                    validation_mse, validation_prediction)

__all__ = [
    "Condition", "DenoiserConfig", "MotionDenoiser", "PackedLayout", "lengths_to_mask",
    "ClassifierFreeGuidance", "DEFAULT_GUIDANCE_SCALE",
    "DiffusionScheduler", "SchedulerConfig", "SchedulerOutput",
    "X0Hook", "sample_loop", "MotionGenerator",
    "TextEncoder", "TEXT_MODEL_NAME", "TEXT_DIM", "check_texts",
    "FeatureCorpus", "load_corpus", "embed_captions", "WindowBatcher", "synthetic_corpus",
    "DenoiserBundle", "load_denoiser", "export_weights",
    "TrainConfig", "TrainResult", "train_denoiser", "make_optimizer", "make_train_step",
    "validation_batch", "validation_prediction", "validation_mse",
]
