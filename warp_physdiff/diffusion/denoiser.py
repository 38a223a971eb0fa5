"""MDM-style transformer denoiser over HumanML3D frames, predicting the clean motion x0.

Input: a noisy motion ``x_t`` (B, T, D) of normalised HumanML3D features (D = 263, 20 fps,
T <= ``max_frames``), the diffusion timestep ``t`` (B,), a :class:`Condition` and a padding mask.
One token is prepended to the frame tokens: the sum of a timestep embedding (sinusoid + MLP, as in
MDM) and a conditioning embedding (projected sentence embedding and/or action-label embedding, or a
learned "no condition" vector for classifier-free guidance). A pre-norm transformer encoder with
sinusoidal positions attends over the token sequence with padded frames masked out; a linear head
maps each frame token back to D features. Padded frames of the output carry no meaning.

The encoder's parameters live in a ``torch.nn.TransformerEncoder`` (so the state_dict keys are
PyTorch's), but :meth:`MotionDenoiser.forward` runs the layers itself (:func:`encoder_layer_forward`):
one packed QKV projection and ``torch.nn.functional.scaled_dot_product_attention`` with one additive
padding mask built once per call in the compute dtype, instead of ``nn.MultiheadAttention``'s
per-layer mask conversion, transposes and dtype casts. Both give the same result up to float
rounding (``tests/test_diffusion_speed.py``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["DenoiserConfig", "Condition", "MotionDenoiser", "PackedLayout", "lengths_to_mask", "attention_bias",
           "encoder_layer_forward"]


@dataclass
class DenoiserConfig:
    """Architecture of :class:`MotionDenoiser` (stored in checkpoints and compared on load)."""

    feature_dim: int = 263
    """Features per frame (HumanML3D: 263)."""
    max_frames: int = 196
    """Longest motion the model takes, in frames (196 = 9.8 s at 20 fps)."""
    width: int = 256
    """Transformer width (token size)."""
    layers: int = 8
    """Number of transformer encoder layers."""
    heads: int = 4
    """Attention heads."""
    ff_width: int = 1024
    """Hidden size of each layer's feed-forward block."""
    dropout: float = 0.1
    """Dropout in attention, feed-forward and on the input tokens."""
    text_dim: int = 384
    """Size of the sentence embeddings the model takes (all-MiniLM-L6-v2: 384; 0 = no text input)."""
    num_actions: int = 0
    """Number of action labels (0 = no action input)."""

    def __post_init__(self) -> None:
        for name in ("feature_dim", "max_frames", "width", "layers", "heads", "ff_width"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: expected a positive integer, got {v!r}")
        for name in ("text_dim", "num_actions"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 0:
                raise ValueError(f"{name}: expected a non-negative integer, got {v!r}")
        if self.width % self.heads:
            raise ValueError(f"heads: expected a divisor of width {self.width}, got {self.heads}")
        if not (0.0 <= self.dropout < 1.0):
            raise ValueError(f"dropout: expected a number in [0, 1), got {self.dropout}")

    @classmethod
    def from_dict(cls, d: dict) -> "DenoiserConfig":
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"denoiser config: unknown fields {sorted(unknown)}")
        return cls(**d)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Condition:
    """What a batch is conditioned on; every field is optional.

    Attributes:
        text_emb: (B, text_dim) float sentence embeddings, or None.
        text_mask: (B,) bool, True where ``text_emb`` is used (None = all True when given).
        action: (B,) int64 action-label indices, or None.
        action_mask: (B,) bool, True where ``action`` is used (None = all True when given).

    A sample with neither text nor action in use is unconditional (the learned null token).
    """

    text_emb: torch.Tensor | None = None
    text_mask: torch.Tensor | None = None
    action: torch.Tensor | None = None
    action_mask: torch.Tensor | None = None

    def batch_size(self) -> int | None:
        for v in (self.text_emb, self.action, self.text_mask, self.action_mask):
            if v is not None:
                return int(v.shape[0])
        return None

    def dropped(self, keep: torch.Tensor) -> "Condition":
        """A copy with samples where ``keep`` (B,) bool is False made unconditional."""
        tm = am = None
        if self.text_emb is not None:
            tm = keep if self.text_mask is None else (self.text_mask & keep)
        if self.action is not None:
            am = keep if self.action_mask is None else (self.action_mask & keep)
        return Condition(self.text_emb, tm, self.action, am)

    @staticmethod
    def cat(a: "Condition", b: "Condition") -> "Condition":
        """Concatenate two conditions of the same kinds along the batch axis."""
        def both(x, y, what):
            if (x is None) != (y is None):
                raise ValueError(f"condition: {what} given in one batch and not the other")
            return None if x is None else torch.cat([x, y], 0)

        def masks(x, mx, my, n):
            if x is None:
                return None
            ones = lambda: torch.ones(n, dtype=torch.bool, device=x.device)  # noqa: E731
            return torch.cat([mx if mx is not None else ones(), my if my is not None else ones()], 0)

        na = a.batch_size() or 0
        return Condition(
            text_emb=both(a.text_emb, b.text_emb, "text_emb"),
            text_mask=masks(a.text_emb, a.text_mask, b.text_mask, na),
            action=both(a.action, b.action, "action"),
            action_mask=masks(a.action, a.action_mask, b.action_mask, na),
        )


@dataclass
class PackedLayout:
    """Where the windows of a packed batch sit in its (R, L) token rows (:meth:`MotionDenoiser.forward_packed`).

    Each window of n frames takes n + 1 consecutive slots of one row: its condition token, then its
    frames; the rest of a row is empty. Attention stays within a window.

    Attributes:
        segment: (R, L) int64 index of the window (0..B-1) each slot belongs to, -1 on empty slots.
        position: (R, L) int64 position in the window: 0 on the condition token, 1..n on the frames
            (0 on empty slots).
        is_cond: (R, L) bool, True on condition tokens.
        is_frame: (R, L) bool, True on frame tokens (the slots the loss counts).
    """

    segment: torch.Tensor
    position: torch.Tensor
    is_cond: torch.Tensor
    is_frame: torch.Tensor

    @staticmethod
    def from_segments(segment: torch.Tensor, position: torch.Tensor) -> "PackedLayout":
        """The layout from ``segment`` and ``position`` alone (a window's slot 0 is its condition token)."""
        used = segment >= 0
        return PackedLayout(segment, position, used & (position == 0), used & (position > 0))

    def attention_bias(self, dtype: torch.dtype) -> torch.Tensor:
        """(R, 1, L, L) additive mask of ``dtype``: 0 between slots of the same window, -inf elsewhere
        (empty slots attend to the empty slots of their row, so no softmax row is all -inf). The
        storage is padded to a multiple of 16 keys, as in :func:`attention_bias`."""
        R, L = self.segment.shape
        width = -(-L // 16) * 16
        bias = torch.zeros(R, 1, L, width, dtype=dtype, device=self.segment.device)
        other = self.segment[:, :, None] != self.segment[:, None, :]
        bias[..., :L].masked_fill_(other[:, None], float("-inf"))
        return bias[..., :L]


def lengths_to_mask(lengths: torch.Tensor, max_frames: int) -> torch.Tensor:
    """(B,) frame counts -> (B, max_frames) bool, True on valid frames."""
    lengths = torch.as_tensor(lengths)
    return torch.arange(max_frames, device=lengths.device)[None, :] < lengths[:, None]


def attention_bias(pad: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """Additive attention mask for :func:`encoder_layer_forward` from a key padding mask.

    Args:
        pad: (B, S) bool, True on padded keys (each row must keep at least one key).
        dtype: the attention's compute dtype (bfloat16 under autocast).

    Returns:
        (B, 1, 1, S) tensor of ``dtype``: 0 on kept keys, -inf on padded ones. Its storage is
        padded to a multiple of 16 keys so that the memory-efficient attention kernel (which wants
        mask strides in multiples of 8 elements) takes it without padding a copy.
    """
    B, S = pad.shape
    width = -(-S // 16) * 16
    bias = torch.zeros(B, 1, 1, width, dtype=dtype, device=pad.device)
    bias[..., :S].masked_fill_(pad[:, None, None, :], float("-inf"))
    return bias[..., :S]


def encoder_layer_forward(layer: nn.TransformerEncoderLayer, x: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """One pre-norm GELU ``nn.TransformerEncoderLayer`` (batch_first, norm_first) on (B, S, E) tokens.

    The same function as ``layer(x, src_key_padding_mask=pad)`` (dropout included when the layer
    is in training mode) with ``bias = attention_bias(pad, dtype)``, computed with one packed QKV
    projection and ``F.scaled_dot_product_attention``.
    """
    attn = layer.self_attn
    B, S, E = x.shape
    H = attn.num_heads
    h = layer.norm1(x)
    qkv = F.linear(h, attn.in_proj_weight, attn.in_proj_bias).view(B, S, 3, H, E // H).permute(2, 0, 3, 1, 4)
    q, k, v = qkv.unbind(0)
    p = attn.dropout if layer.training else 0.0
    a = F.scaled_dot_product_attention(q, k, v, attn_mask=bias.to(q.dtype), dropout_p=p)
    a = a.transpose(1, 2).reshape(B, S, E)
    x = x + layer.dropout1(attn.out_proj(a))
    h = layer.linear2(layer.dropout(F.gelu(layer.linear1(layer.norm2(x)))))
    return x + layer.dropout2(h)


def _sinusoid(positions: torch.Tensor, dim: int) -> torch.Tensor:
    """Transformer sinusoidal encoding of (N,) positions -> (N, dim)."""
    half = dim // 2
    freq = torch.exp(-math.log(10000.0) * torch.arange(half, device=positions.device, dtype=torch.float32) / half)
    ang = positions.float()[:, None] * freq[None, :]
    out = torch.cat([torch.sin(ang), torch.cos(ang)], -1)
    if dim % 2:
        out = torch.cat([out, torch.zeros_like(out[:, :1])], -1)
    return out


class MotionDenoiser(nn.Module):
    """Transformer denoiser ``x0 = f(x_t, t, condition, mask)`` (see the module docstring)."""

    def __init__(self, config: DenoiserConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or DenoiserConfig()
        self.input_proj = nn.Linear(c.feature_dim, c.width)
        self.time_mlp = nn.Sequential(nn.Linear(c.width, c.width), nn.SiLU(), nn.Linear(c.width, c.width))
        self.text_proj = nn.Linear(c.text_dim, c.width) if c.text_dim else None
        self.action_emb = nn.Embedding(c.num_actions, c.width) if c.num_actions else None
        self.null_cond = nn.Parameter(torch.zeros(c.width))
        self.register_buffer("pos_enc", _sinusoid(torch.arange(c.max_frames + 1), c.width), persistent=False)
        self.input_dropout = nn.Dropout(c.dropout)
        layer = nn.TransformerEncoderLayer(c.width, c.heads, c.ff_width, c.dropout, activation="gelu",
                                           batch_first=True, norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, c.layers, enable_nested_tensor=False)
        self.final_norm = nn.LayerNorm(c.width)
        self.output_proj = nn.Linear(c.width, c.feature_dim)

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def condition_embedding(self, cond: Condition, batch: int, device) -> torch.Tensor:
        """(B, width) conditioning vector: text + action embeddings, or the null vector if neither."""
        c = self.config
        total = torch.zeros(batch, c.width, device=device)
        used = torch.zeros(batch, dtype=torch.bool, device=device)
        if cond.text_emb is not None:
            if self.text_proj is None:
                raise ValueError("condition: text_emb given to a model built without text input (text_dim=0)")
            if cond.text_emb.shape != (batch, c.text_dim):
                raise ValueError(f"text_emb: expected shape ({batch}, {c.text_dim}), got {tuple(cond.text_emb.shape)}")
            m = cond.text_mask if cond.text_mask is not None else torch.ones(batch, dtype=torch.bool, device=device)
            total = total + self.text_proj(cond.text_emb.to(total.dtype)) * m[:, None].to(total.dtype)
            used = used | m
        if cond.action is not None:
            if self.action_emb is None:
                raise ValueError("condition: action given to a model built without action labels (num_actions=0)")
            a = cond.action.long()
            if a.shape != (batch,):
                raise ValueError(f"action: expected shape ({batch},), got {tuple(a.shape)}")
            # Range checked on CPU tensors only: on an accelerator it would stall every step (and it
            # is skipped while torch.compile traces, where it would break the graph).
            if a.device.type == "cpu" and not torch.compiler.is_compiling() and a.numel() and (int(a.min()) < 0 or int(a.max()) >= c.num_actions):
                raise ValueError(f"action: expected indices in [0, {c.num_actions}), got [{int(a.min())}, {int(a.max())}]")
            m = cond.action_mask if cond.action_mask is not None else torch.ones(batch, dtype=torch.bool, device=device)
            total = total + self.action_emb(a) * m[:, None].to(total.dtype)
            used = used | m
        return torch.where(used[:, None], total, self.null_cond[None, :].to(total.dtype))

    def forward(self, x: torch.Tensor, timesteps: torch.Tensor, cond: Condition,
                mask: torch.Tensor | None = None) -> torch.Tensor:
        """Predict x0.

        Args:
            x: (B, T, feature_dim) noisy normalised features, T <= max_frames.
            timesteps: (B,) int64 training-chain timesteps (or a scalar for the whole batch).
            cond: the :class:`Condition` (batch size B).
            mask: (B, T) bool, True on valid frames (None = all valid).

        Returns:
            (B, T, feature_dim) predicted x0; frames where ``mask`` is False are unspecified.
        """
        c = self.config
        if x.ndim != 3 or x.shape[2] != c.feature_dim:
            raise ValueError(f"x: expected shape (B, T, {c.feature_dim}), got {tuple(x.shape)}")
        B, T, _ = x.shape
        if not (1 <= T <= c.max_frames):
            raise ValueError(f"x: expected 1 to {c.max_frames} frames, got {T}")
        t = torch.as_tensor(timesteps, device=x.device).long()
        if t.ndim == 0:
            t = t.expand(B)
        if t.shape != (B,):
            raise ValueError(f"timesteps: expected shape ({B},), got {tuple(t.shape)}")
        nb = cond.batch_size()
        if nb is not None and nb != B:
            raise ValueError(f"cond: expected batch size {B}, got {nb}")
        if mask is None:
            mask = torch.ones(B, T, dtype=torch.bool, device=x.device)
        elif mask.shape != (B, T):
            raise ValueError(f"mask: expected shape ({B}, {T}), got {tuple(mask.shape)}")
        emb = self.time_mlp(_sinusoid(t, c.width)) + self.condition_embedding(cond, B, x.device)
        tokens = torch.cat([emb[:, None, :].to(x.dtype), self.input_proj(x)], 1)
        tokens = self.input_dropout(tokens + self.pos_enc[: T + 1][None].to(tokens.dtype))
        pad = torch.cat([torch.zeros(B, 1, dtype=torch.bool, device=x.device), ~mask.bool()], 1)
        h = tokens
        dev = x.device.type
        dtype = torch.get_autocast_dtype(dev) if torch.is_autocast_enabled(dev) else tokens.dtype
        bias = attention_bias(pad, dtype)
        for layer in self.encoder.layers:
            h = encoder_layer_forward(layer, h, bias)
        return self.output_proj(self.final_norm(h[:, 1:]))

    def forward_packed(self, x: torch.Tensor, timesteps: torch.Tensor, cond: Condition,
                       layout: PackedLayout) -> torch.Tensor:
        """Predict x0 for B windows packed into R rows of L token slots (no padding to ``max_frames``).

        The same function as :meth:`forward` on each window (up to float rounding): the condition
        token, sinusoidal positions restarting at each window, attention within each window.

        Args:
            x: (R, L, feature_dim) noisy normalised features on the frame slots (other slots ignored).
            timesteps: (B,) int64 training-chain timestep of each window.
            cond: the :class:`Condition` of the B windows.
            layout: the :class:`PackedLayout` (windows of at most ``max_frames`` frames).

        Returns:
            (R, L, feature_dim) predicted x0 on the frame slots (other slots unspecified).
        """
        c = self.config
        if x.ndim != 3 or x.shape[2] != c.feature_dim:
            raise ValueError(f"x: expected shape (R, L, {c.feature_dim}), got {tuple(x.shape)}")
        R, L, _ = x.shape
        if layout.segment.shape != (R, L) or layout.position.shape != (R, L):
            raise ValueError(f"layout: expected segment and position of shape ({R}, {L}), got "
                             f"{tuple(layout.segment.shape)} and {tuple(layout.position.shape)}")
        t = torch.as_tensor(timesteps, device=x.device).long()
        B = t.shape[0] if t.ndim == 1 else -1
        nb = cond.batch_size()
        if t.ndim != 1 or (nb is not None and nb != B):
            raise ValueError(f"timesteps, cond: expected one timestep and one condition per window, got "
                             f"timesteps of shape {tuple(t.shape)} and a condition of batch size {nb}")
        emb = self.time_mlp(_sinusoid(t, c.width)) + self.condition_embedding(cond, B, x.device)
        seg = layout.segment.clamp_min(0)
        tokens = torch.where(layout.is_cond[..., None], emb[seg].to(x.dtype), self.input_proj(x).to(x.dtype))
        tokens = self.input_dropout(tokens + self.pos_enc[layout.position].to(tokens.dtype))
        dev = x.device.type
        bias = layout.attention_bias(torch.get_autocast_dtype(dev) if torch.is_autocast_enabled(dev) else tokens.dtype)
        h = tokens
        for layer in self.encoder.layers:
            h = encoder_layer_forward(layer, h, bias)
        return self.output_proj(self.final_norm(h))
