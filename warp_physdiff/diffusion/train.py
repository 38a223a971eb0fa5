"""Train the motion denoiser on a corpus folder's HumanML3D features.

x0-prediction with the plain masked MSE on normalised features (MDM's HumanML3D objective),
10% condition dropout for classifier-free guidance, AdamW with warmup and cosine decay, an EMA of
the weights (the EMA is what sampling uses), bf16 autocast on CUDA, every frame of the split on the
training device. ``OUT/ckpt.pt`` is written atomically every ``ckpt_every`` steps and at the end
(also on a ``max_minutes`` stop, SIGTERM or Ctrl-C, which end the run after the current step); a run
on the same ``OUT`` resumes from it.
TensorBoard logs go to ``OUT/tb`` and the same scalars to ``OUT/log.jsonl``.
"""

from __future__ import annotations

import copy
import json
import math
import signal
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.profiler import record_function
from tqdm.auto import tqdm

from .checkpoint import check_architecture, read_checkpoint, save_checkpoint
from .data import WindowBatcher, load_corpus
from .denoiser import DenoiserConfig, MotionDenoiser
from .scheduler import DiffusionScheduler, SchedulerConfig

__all__ = ["TrainConfig", "TrainResult", "train_denoiser", "make_optimizer", "make_train_step",
           "validation_batch", "validation_prediction", "validation_mse"]


@dataclass
class TrainConfig:
    """Settings of :func:`train_denoiser`."""

    corpus: str = ""
    """Corpus folder with ``features/`` and caption embeddings (``text_emb.npy``)."""
    out: str = "runs/diffusion"
    """Run folder: ``ckpt.pt``, ``tb/`` and ``config.json``."""
    steps: int = 60_000
    """Total optimisation steps (a resumed run continues up to this)."""
    batch_size: int = 256
    """Windows per step."""
    lr: float = 2e-4
    """Peak learning rate (AdamW)."""
    min_lr_ratio: float = 0.1
    """Final learning rate of the cosine decay as a fraction of ``lr``."""
    warmup_steps: int = 1000
    """Linear warmup steps."""
    weight_decay: float = 0.01
    """AdamW weight decay (not applied to biases, norms and embeddings)."""
    grad_clip: float = 1.0
    """Gradient norm clip (0 = off)."""
    ema_decay: float = 0.9995
    """EMA decay of the sampling weights per step."""
    cond_dropout: float = 0.1
    """Fraction of samples trained unconditionally (classifier-free guidance)."""
    use_text: bool = True
    """Condition on caption embeddings."""
    use_actions: bool = True
    """Condition on action labels (the corpus's content names)."""
    min_frames: int = 40
    """Shortest random window in frames (2 s at 20 fps)."""
    canonical_windows: bool = False
    """Train on each window's own features (its own floor, first facing and heading edges, as a
    clip's features start; :func:`~warp_physdiff.motion.humanml3d.canonical_windows`) instead of
    rows cut from the clip's features; the validation windows likewise."""
    facing_sigma: float = 20.0
    """The corpus's heading smoothing [frames] (``features/meta.json`` ``facing_sigma``), for
    ``canonical_windows``."""
    clip_start_fraction: float = 0.0
    """Fraction of the training windows that start at their clip's first frame, the rest uniformly
    (MDM trains on whole HumanML3D clips, which begin where the captured motion begins; the
    validation windows are drawn as in earlier runs, uniformly)."""
    pack_tokens: int = 0
    """Slots per row of packed batches (>= max_frames + 1; 256 for 196) instead of padded windows (0 = off)."""
    val_every: int = 1000
    """Steps between validation losses on a fixed val batch (0 = off)."""
    log_every: int = 100
    """Steps between TensorBoard scalars."""
    ckpt_every: int = 5000
    """Steps between checkpoints."""
    max_minutes: float = 0.0
    """Stop (and checkpoint) after this many minutes of this run (0 = no limit)."""
    device: str = "auto"
    """``"auto"`` (CUDA if present), ``"cpu"`` or ``"cuda"``."""
    amp: bool = True
    """bf16 autocast on CUDA (ignored on CPU)."""
    compile: bool = False
    """``torch.compile`` the model's forward (meant for CUDA; the first steps compile, ~1 min)."""
    compile_mode: str = "default"
    """``torch.compile`` mode: default, reduce-overhead (CUDA graphs), max-autotune(-no-cudagraphs)."""
    cpu_threads: int = 0
    """torch intra-op threads for a CPU run (0 = torch's default)."""
    seed: int = 0
    """Seed of weights and batches."""
    resume: bool = True
    """Continue from ``OUT/ckpt.pt`` when it exists."""
    init_from: str = ""
    """A denoiser checkpoint (``ckpt.pt`` or exported weights) whose weights (its EMA) start a new
    run, e.g. a fine-tune on features of another corpus build: the architecture and action labels
    must match; optimizer, step count and feature statistics are this run's. Ignored when the run
    resumes from ``OUT/ckpt.pt``. "" = random initial weights."""
    progress: bool = True
    """Show a tqdm bar."""
    denoiser: DenoiserConfig = field(default_factory=DenoiserConfig)
    """Architecture (``text_dim`` and ``num_actions`` are set from the corpus)."""
    scheduler: SchedulerConfig = field(default_factory=SchedulerConfig)
    """Noise schedule."""

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected a positive integer, got {getattr(self, name)}")
        if not (0.0 <= self.cond_dropout < 1.0):
            raise ValueError(f"cond_dropout: expected a number in [0, 1), got {self.cond_dropout}")
        if not (self.use_text or self.use_actions):
            raise ValueError("use_text, use_actions: at least one conditioning input is needed")
        if self.device not in ("auto", "cpu", "cuda"):
            raise ValueError(f"device: expected 'auto', 'cpu' or 'cuda', got {self.device!r}")
        if self.compile_mode not in ("default", "reduce-overhead", "max-autotune", "max-autotune-no-cudagraphs"):
            raise ValueError(f"compile_mode: expected 'default', 'reduce-overhead', 'max-autotune' or "
                             f"'max-autotune-no-cudagraphs', got {self.compile_mode!r}")
        if self.pack_tokens and self.pack_tokens < self.denoiser.max_frames + 1:
            raise ValueError(f"pack_tokens: expected 0 or at least max_frames + 1 = {self.denoiser.max_frames + 1}, "
                             f"got {self.pack_tokens}")
        if not (math.isfinite(self.facing_sigma) and self.facing_sigma >= 0):
            raise ValueError(f"facing_sigma: expected a number >= 0 of frames, got {self.facing_sigma!r}")
        if not (0.0 <= self.clip_start_fraction <= 1.0):
            raise ValueError(f"clip_start_fraction: expected a number in [0, 1], got {self.clip_start_fraction!r}")
        if self.max_minutes < 0:
            raise ValueError(f"max_minutes: expected a number >= 0, got {self.max_minutes}")


@dataclass
class TrainResult:
    """What a training run did.

    Attributes:
        checkpoint: path of ``ckpt.pt``.
        step: steps done in total (including resumed ones).
        steps_this_run: steps done by this call.
        loss: mean training loss over the last ``log_every`` steps.
        val_loss: last validation loss (NaN if never computed).
        steps_per_second: optimisation steps per second in this run.
    """

    checkpoint: Path
    step: int
    steps_this_run: int
    loss: float
    val_loss: float
    steps_per_second: float


class _ScalarLog:
    """Scalars to TensorBoard (``OUT/tb``, when tensorboard is installed) and to ``OUT/log.jsonl``."""

    def __init__(self, out: Path) -> None:
        try:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(out / "tb"))
        except ImportError:
            print("tensorboard is not installed: scalars go to log.jsonl only")
            self._tb = None
        self._file = open(out / "log.jsonl", "a", buffering=1)  # line-buffered: readable while training

    def add_scalar(self, tag: str, value: float, step: int) -> None:
        if self._tb is not None:
            self._tb.add_scalar(tag, value, step)
        self._file.write(json.dumps({"step": step, "tag": tag, "value": float(value), "time": time.time()}) + "\n")

    def flush(self) -> None:
        if self._tb is not None:
            self._tb.flush()
        self._file.flush()

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()
        self._file.close()


def _lr_at(cfg: TrainConfig, step: int) -> float:
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    frac = min(1.0, (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps))
    return cfg.lr * (cfg.min_lr_ratio + (1 - cfg.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * frac)))


def _param_groups(model: torch.nn.Module, weight_decay: float):
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        (decay if p.ndim >= 2 and "emb" not in name and "null" not in name else no_decay).append(p)
    return [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]


def _condition_dropout(cond, batch: int, cfg: TrainConfig, generator, device):
    """Drop the whole condition for ``cond_dropout`` of the samples; with both inputs, the kept
    samples get text only, action only or both with probability 1/3 each."""
    keep = torch.rand(batch, generator=generator, device=device) >= cfg.cond_dropout
    if cond.text_emb is not None and cond.action is not None:
        u = torch.rand(batch, generator=generator, device=device)
        text_on = keep & ((u < 1 / 3) | (u >= 2 / 3))
        act_on = keep & (u >= 1 / 3)
        cond.text_mask = text_on if cond.text_mask is None else cond.text_mask & text_on
        cond.action_mask = act_on
        return cond
    return cond.dropped(keep)


def make_optimizer(model: torch.nn.Module, cfg: TrainConfig, device) -> torch.optim.AdamW:
    """AdamW over ``model`` with :func:`_param_groups`: the fused kernel on CUDA (one launch for
    all parameters), the multi-tensor (``foreach``) path elsewhere. Both compute the same update
    as the per-parameter loop up to float rounding."""
    fused = torch.device(device).type == "cuda"
    return torch.optim.AdamW(_param_groups(model, cfg.weight_decay), lr=cfg.lr, betas=(0.9, 0.999),
                             fused=True if fused else None, foreach=None if fused else True)


def _set_optimizer_path(opt: torch.optim.Optimizer, fused: bool) -> None:
    """Keep the fused/foreach choice after ``load_state_dict``, which restores the saved groups' flags
    and places the step counters by them: the fused kernel wants its counters (float32) on the
    parameters' device, the foreach path on the host. So a checkpoint of either path resumes on
    either (the run checkpoints written before the fused path included)."""
    for g in opt.param_groups:
        g["fused"], g["foreach"] = (True, None) if fused else (None, True)
        for p in g["params"]:
            state = opt.state.get(p)
            if state and torch.is_tensor(state.get("step")):
                state["step"] = state["step"].to(device=p.device if fused else "cpu", dtype=torch.float32)


def make_train_step(model: torch.nn.Module, opt: torch.optim.Optimizer, batcher: WindowBatcher,
                    scheduler: DiffusionScheduler, cfg: TrainConfig, generator: torch.Generator,
                    ema: torch.nn.Module | None = None, forward=None, host_rng: np.random.Generator | None = None):
    """The training step of :func:`train_denoiser`, as a function ``step_fn(step) -> loss``.

    Args:
        model: the denoiser being trained (in training mode).
        opt: its optimizer (:func:`make_optimizer`).
        batcher: batches of ``cfg.batch_size`` windows on the training device.
        scheduler: the noise schedule.
        cfg: batch size, learning-rate schedule, condition dropout, clipping, EMA decay, autocast.
        generator: torch generator on the batcher's device (batches, dropout, timesteps, noise).
        ema: the EMA copy of ``model`` updated after each step (None = no EMA).
        forward: what to call for the model's forward (``torch.compile(model)``, or of
            ``model.forward_packed`` with ``cfg.pack_tokens``; None = the model's own).
        host_rng: numpy generator of the packed batches' draw (``cfg.pack_tokens``; None = seeded
            with ``cfg.seed``).

    Returns:
        ``step_fn(step: int) -> torch.Tensor``: one optimisation step at global step ``step``
        (learning rate :func:`_lr_at`, EMA decay ``min(ema_decay, (1 + step) / (10 + step))``),
        returning the detached scalar loss on the device. It reads nothing back to the host, so a
        CUDA step is queued without waiting for the GPU. Its phases are labelled for
        ``torch.profiler`` (``train.batch``, ``train.forward``, ``train.backward``,
        ``train.optimizer``, ``train.ema``).
    """
    device = batcher.device
    use_amp = cfg.amp and device.type == "cuda"
    packed = cfg.pack_tokens > 0
    fwd = forward if forward is not None else (model.forward_packed if packed else model)
    rng = host_rng if host_rng is not None else np.random.default_rng(cfg.seed)
    params = [p for p in model.parameters()]
    ema_params = list(ema.parameters()) if ema is not None else []

    def step_fn(step: int) -> torch.Tensor:
        lr = _lr_at(cfg, step)
        for g in opt.param_groups:
            g["lr"] = lr
        with record_function("train.batch"):
            if packed:
                x0, mask, cond = batcher.sample_packed(cfg.batch_size, cfg.pack_tokens, rng)
                layout, mask = mask, mask.is_frame
            else:
                x0, mask, cond = batcher.sample(cfg.batch_size, generator)
            cond = _condition_dropout(cond, cfg.batch_size, cfg, generator, device)
            t = scheduler.sample_timesteps(cfg.batch_size, device, generator)
            noise = torch.randn(x0.shape, generator=generator, device=device)
            if packed:  # each slot noised at its window's timestep
                xt = scheduler.add_noise(x0.flatten(0, 1), noise.flatten(0, 1),
                                         t[layout.segment.clamp_min(0)].flatten()).view_as(x0)
            else:
                xt = scheduler.add_noise(x0, noise, t)
        with record_function("train.forward"), torch.autocast(device.type, torch.bfloat16, enabled=use_amp):
            pred = fwd(xt, t, cond, layout) if packed else fwd(xt, t, cond, mask)
            loss = masked_mse(pred, x0, mask)
        with record_function("train.backward"):
            opt.zero_grad(set_to_none=True)
            loss.backward()
        with record_function("train.optimizer"):
            if cfg.grad_clip:
                torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
            opt.step()
        if ema is not None:
            with record_function("train.ema"), torch.no_grad():
                d = min(cfg.ema_decay, (1 + step) / (10 + step))
                torch._foreach_lerp_(ema_params, params, 1 - d)
        return loss.detach()

    return step_fn


def masked_mse(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error over valid frames: pred, target (B, T, D), mask (B, T) bool -> scalar."""
    m = mask[..., None].to(pred.dtype)
    return ((pred.float() - target.float()) ** 2 * m).sum() / (m.sum() * pred.shape[-1]).clamp_min(1.0)


def validation_batch(batcher: WindowBatcher, num_windows: int, num_train_timesteps: int, seed: int = 12345):
    """The fixed validation batch of a run: windows, timesteps and noise from one seeded generator.

    Args:
        batcher: the val split's batcher (its normalisation is the one the model expects).
        num_windows: windows in the batch (training uses ``min(batch_size, 256)``).
        num_train_timesteps: timesteps of the schedule; the batch's are spread evenly over
            ``0 .. num_train_timesteps - 1``.
        seed: seed of the generator on the batcher's device (the same seed draws the same windows
            and noise on the same device type, whatever the normalisation).

    Returns:
        ``(x0, mask, cond, t, noise)``: x0 and noise (B, max_frames, D), mask (B, max_frames),
        the :class:`Condition` and t (B,) int64.
    """
    gen = torch.Generator(device=batcher.device).manual_seed(seed)
    x0, mask, cond = batcher.sample(num_windows, gen)
    t = torch.linspace(0, num_train_timesteps - 1, x0.shape[0], device=batcher.device).long()
    noise = torch.randn(x0.shape, generator=gen, device=batcher.device)
    return x0, mask, cond, t, noise


def validation_prediction(model: torch.nn.Module, scheduler: DiffusionScheduler, batch, amp: bool = False) -> torch.Tensor:
    """The model's x0 prediction (B, max_frames, D) on a :func:`validation_batch` (no guidance)."""
    x0, mask, cond, t, noise = batch
    with torch.no_grad(), torch.autocast(x0.device.type, torch.bfloat16, enabled=amp):
        return model(scheduler.add_noise(x0, noise, t), t, cond, mask).float()


def validation_mse(model: torch.nn.Module, scheduler: DiffusionScheduler, batch, amp: bool = False) -> float:
    """Masked x0 MSE of ``model`` on a :func:`validation_batch`, in the batch's normalised units."""
    x0, mask = batch[0], batch[1]
    return float(masked_mse(validation_prediction(model, scheduler, batch, amp), x0, mask))


class _StopOnSignal:
    """SIGTERM or SIGINT ends training after the current step (checkpointed, then exported by the
    command) instead of killing it: a scheduler's preemption or Ctrl-C loses no steps. Installed
    only in the main thread (signal handlers cannot be set elsewhere)."""

    def __init__(self):
        self.signal_name = ""
        self._old = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT):
                self._old[sig] = signal.signal(sig, self._handle)

    def _handle(self, signum, frame):
        self.signal_name = signal.Signals(signum).name

    def restore(self):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}


def train_denoiser(cfg: TrainConfig) -> TrainResult:
    """Train (or resume) a denoiser as set by ``cfg``; returns a :class:`TrainResult`."""
    if not cfg.corpus:
        raise ValueError("corpus: expected the path of a corpus folder with features")
    device = torch.device("cuda" if cfg.device == "auto" and torch.cuda.is_available() else
                          ("cpu" if cfg.device == "auto" else cfg.device))
    if device.type == "cpu" and cfg.cpu_threads > 0:
        torch.set_num_threads(cfg.cpu_threads)
    if device.type == "cuda":
        torch.backends.cuda.matmul.allow_tf32 = True
        torch.backends.cudnn.allow_tf32 = True
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    ckpt_path = out / "ckpt.pt"

    train = load_corpus(cfg.corpus, "train", require_text=cfg.use_text)
    arch = copy.deepcopy(cfg.denoiser)
    arch.feature_dim = int(train.mean.shape[0])
    arch.text_dim = int(train.text_emb.shape[1]) if cfg.use_text else 0
    arch.num_actions = len(train.action_names) if cfg.use_actions else 0
    arch = DenoiserConfig.from_dict(arch.to_dict())
    batcher = WindowBatcher(train, arch.max_frames, cfg.min_frames, device, cfg.use_text, cfg.use_actions,
                            cfg.canonical_windows, cfg.facing_sigma, cfg.clip_start_fraction)
    try:
        val = load_corpus(cfg.corpus, "val", require_text=cfg.use_text) if cfg.val_every else None
    except ValueError:
        val = None
    if val is not None:
        val.mean, val.std = train.mean, train.std
        val_batcher = WindowBatcher(val, arch.max_frames, cfg.min_frames, device, cfg.use_text, cfg.use_actions,
                                    cfg.canonical_windows, cfg.facing_sigma)

    torch.manual_seed(cfg.seed)
    model = MotionDenoiser(arch).to(device)
    ema = copy.deepcopy(model).eval().requires_grad_(False)
    opt = make_optimizer(model, cfg, device)
    scheduler = DiffusionScheduler(cfg.scheduler)
    gen = torch.Generator(device=device).manual_seed(cfg.seed)
    step = 0
    if cfg.resume and ckpt_path.is_file():
        data = read_checkpoint(ckpt_path, map_location=device)
        check_architecture(data["denoiser"], arch, str(ckpt_path))
        if list(data.get("actions", [])) != (train.action_names if cfg.use_actions else []):
            raise ValueError(f"checkpoint: {ckpt_path} was trained on other action labels than this corpus")
        model.load_state_dict(data["model"])
        ema.load_state_dict(data["ema"])
        opt.load_state_dict(data["optimizer"])
        _set_optimizer_path(opt, fused=device.type == "cuda")
        step = int(data["step"])
        gen.manual_seed(cfg.seed + step)
    elif cfg.init_from:
        data = read_checkpoint(cfg.init_from, map_location=device)
        if "denoiser" not in data or "model" not in data:
            raise ValueError(f"init_from: {cfg.init_from} is not a diffusion denoiser checkpoint")
        check_architecture(data["denoiser"], arch, str(cfg.init_from))
        if list(data.get("actions", [])) != (train.action_names if cfg.use_actions else []):
            raise ValueError(f"init_from: {cfg.init_from} was trained on other action labels than this corpus")
        model.load_state_dict(data.get("ema", data["model"]))
        ema.load_state_dict(model.state_dict())
    (out / "config.json").write_text(json.dumps(asdict(cfg) | {"denoiser": arch.to_dict()}, indent=1))

    def payload():
        return {"denoiser": arch.to_dict(), "scheduler": asdict(cfg.scheduler),
                "actions": train.action_names if cfg.use_actions else [], "text_model": train.text_model if cfg.use_text else "",
                "mean": torch.from_numpy(train.mean), "std": torch.from_numpy(train.std), "fps": train.fps,
                "model": model.state_dict(), "ema": ema.state_dict(), "optimizer": opt.state_dict(),
                "step": step, "train": asdict(cfg)}

    own = model.forward_packed if cfg.pack_tokens else model
    fwd = torch.compile(own, mode=cfg.compile_mode) if cfg.compile else own
    use_amp = cfg.amp and device.type == "cuda"
    writer = _ScalarLog(out)
    if val is not None:
        vbatch = validation_batch(val_batcher, min(cfg.batch_size, 256), scheduler.num_train_timesteps)

    def val_loss() -> float:
        return validation_mse(ema, scheduler, vbatch, amp=use_amp)

    print(f"denoiser: {model.num_parameters() / 1e6:.2f} M parameters, {arch.layers} layers, width {arch.width}; "
          f"{batcher.num_clips} train clips, {train.num_frames} frames; device {device}; from step {step}")
    start_step, t0 = step, time.time()
    running, n_running, last_loss, last_val = 0.0, 0, float("nan"), float("nan")
    bar = tqdm(total=cfg.steps, initial=step, desc="train", disable=not cfg.progress)
    model.train()
    train_step = make_train_step(model, opt, batcher, scheduler, cfg, gen, ema=ema, forward=fwd,
                                 host_rng=np.random.default_rng(cfg.seed + step))
    stop = _StopOnSignal()
    try:
        while step < cfg.steps:
            if cfg.max_minutes and time.time() - t0 > 60 * cfg.max_minutes:
                print(f"max_minutes={cfg.max_minutes} reached at step {step}")
                break
            if stop.signal_name:
                print(f"{stop.signal_name} received: stopping at step {step}", flush=True)
                break
            lr = _lr_at(cfg, step)
            loss = train_step(step)
            step += 1
            running += loss  # a device tensor: read back only at log steps
            n_running += 1
            bar.update(1)
            if step % cfg.log_every == 0 or step == cfg.steps:
                last_loss = float(running) / n_running
                running, n_running = 0.0, 0
                writer.add_scalar("losses/train_mse", last_loss, step)
                writer.add_scalar("charts/lr", lr, step)
                writer.add_scalar("charts/steps_per_second", (step - start_step) / (time.time() - t0), step)
                bar.set_postfix(loss=f"{last_loss:.4f}")
            if val is not None and cfg.val_every and (step % cfg.val_every == 0 or step == cfg.steps):
                last_val = val_loss()
                writer.add_scalar("losses/val_mse_ema", last_val, step)
                if not cfg.progress:
                    rate = (step - start_step) / (time.time() - t0)
                    # before the first log step, the mean of the steps so far rather than nan
                    shown = float(running) / n_running if math.isnan(last_loss) and n_running else last_loss
                    print(f"step {step}: train mse {shown:.4f}, val mse (EMA) {last_val:.4f}, "
                          f"lr {lr:.2e}, {rate:.1f} steps/s", flush=True)
            if step % cfg.ckpt_every == 0:
                save_checkpoint(ckpt_path, payload())
    finally:
        stop.restore()
        bar.close()
        save_checkpoint(ckpt_path, payload())
        writer.flush()
        writer.close()
    if n_running:
        last_loss = float(running) / n_running
    elapsed = max(time.time() - t0, 1e-9)
    return TrainResult(ckpt_path, step, step - start_step, last_loss, last_val, (step - start_step) / elapsed)
