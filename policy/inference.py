"""An inference-only copy of a raster ``ParkingModel``: the same function, rearranged for speed.

``FastPredictor(model).predict(data)`` returns what ``model.predict(data)`` returns — the greedy
tokens [BOS, a, s, r] and the segmentation logits — computed with rewrites that are exact in real
arithmetic and differ only by float32 rounding (tested: identical tokens, logits within 1e-4):

* every BatchNorm of the BEV encoder and of the segmentation head is folded into the convolution
  before it (eval mode: ``y = (conv(x) - mean) * gamma / sqrt(var + eps) + beta``);
* convolutions run on channels-last tensors (the layout the CPU kernels want; NCHW costs a
  reorder before and after every convolution);
* the segmentation head applies each 1 x 1 convolution *before* the bilinear 2x upsampling
  instead of after it (both are linear per pixel and the bilinear weights sum to one, so they
  commute; the convolution then runs on a quarter of the pixels), and skips the final resize when
  the map already has the BEV's size (a same-size bilinear resize is the identity);
* the BEV encoder's 2x bilinear input resize and its 7 x 7 stride-2 stem are one 5 x 5 stride-1
  convolution of the raster away from the border (`_UpStem`), the border strips computed the
  original way;
* the Transformer encoder runs batch first, written out around ``scaled_dot_product_attention``
  (`_TokenEncoder`; same weights, no transposes);
* the decoder decodes incrementally (`_CachedDecoder`): the cross-attention keys and values of
  the fused tokens are projected once per decision instead of once per decoded token, and each
  step runs only the newest position through the layers against cached self-attention keys and
  values. Under the causal mask an earlier position's activations never depend on a later token,
  so this is the same function as re-running the whole prefix (the released loop).

The model itself is not modified; training and the released decoding loop keep using it.
``python benchmarks/bench_policy.py`` measures both paths side by side.
"""

from __future__ import annotations

import copy
from collections.abc import Generator
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F

from policy.model import ParkingModel
from policy.resnet import BasicBlock, ResNetBevEncoder
from policy.target import target_channel
from policy.tokenizer import BOS, FRAME_TOKENS, PAD

__all__ = ["FastPredictor", "greedy_decode"]

_CL = torch.channels_last


def _fold(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> nn.Conv2d:
    """A convolution with bias computing ``bn(conv(x))`` in eval mode."""
    assert bn.running_mean is not None and bn.running_var is not None
    scale = bn.weight.detach() / torch.sqrt(bn.running_var + bn.eps)
    out = nn.Conv2d(conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride,  # type: ignore[arg-type]
                    conv.padding, conv.dilation, conv.groups, bias=True)  # type: ignore[arg-type]
    bias = conv.bias.detach() if conv.bias is not None else torch.zeros_like(bn.running_mean)
    with torch.no_grad():
        out.weight.copy_(conv.weight.detach() * scale[:, None, None, None])
        out.bias.copy_((bias - bn.running_mean) * scale + bn.bias.detach())  # type: ignore[union-attr]
    return out


class _Block(nn.Module):
    def __init__(self, b: BasicBlock) -> None:
        super().__init__()
        self.conv1 = _fold(b.conv1, b.bn1)
        self.conv2 = _fold(b.conv2, b.bn2)
        self.down = (_fold(b.downsample[0], b.downsample[1])  # type: ignore[arg-type]
                     if b.downsample is not None else None)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.down is None else self.down(x)
        return F.relu_(self.conv2(F.relu_(self.conv1(x))) + identity)


#: 1-D weights of "bilinear 2x upsampling (align_corners=False), then tap k of a 7-tap stride-2
#: convolution with padding 3" on the input offsets -2..2 of the output's own pixel, away from the
#: border: tap k reads upsampled pixel 2o + k - 3, which mixes two input pixels 0.25 / 0.75
_UP_TAPS = torch.tensor([[0.75, 0.25, 0.0, 0.0, 0.0],   # k = 0: up[2(o-2)+1] = .75 x[o-2] + .25 x[o-1]
                         [0.25, 0.75, 0.0, 0.0, 0.0],   # k = 1: up[2(o-1)]   = .25 x[o-2] + .75 x[o-1]
                         [0.0, 0.75, 0.25, 0.0, 0.0],   # k = 2: up[2(o-1)+1] = .75 x[o-1] + .25 x[o]
                         [0.0, 0.25, 0.75, 0.0, 0.0],   # k = 3: up[2o]       = .25 x[o-1] + .75 x[o]
                         [0.0, 0.0, 0.75, 0.25, 0.0],   # k = 4: up[2o+1]     = .75 x[o]   + .25 x[o+1]
                         [0.0, 0.0, 0.25, 0.75, 0.0],   # k = 5: up[2(o+1)]   = .25 x[o]   + .75 x[o+1]
                         [0.0, 0.0, 0.0, 0.75, 0.25]],  # k = 6: up[2(o+1)+1] = .75 x[o+1] + .25 x[o+2]
                        dtype=torch.float64)


#: below this batch the four strip passes cost more than the resize they save (batch 1: +9 %;
#: batch 384: -14 %, benchmarks/bench_policy.py); both paths are the same function
UP_STEM_MIN_BATCH = 8


def _stem_taps(n: int) -> torch.Tensor:
    """``M[o, k, i]`` (n, 7, n), float64: the weight of input pixel ``i`` in tap ``k`` of output
    ``o`` of "bilinear 2x upsampling (align_corners=False), then a 7-tap stride-2 convolution with
    zero padding 3" along one axis of length ``n`` — the clamped edge and the padding included.
    Away from the border, ``M[o, :, o-2:o+3]`` is `_UP_TAPS`. Built by upsampling the identity
    (PyTorch's 2-D bilinear resize is this 1-D one along each axis)."""
    eye = torch.eye(n, dtype=torch.float64)[None]  # channel i = the unit image e_i
    up = F.interpolate(eye, size=2 * n, mode="linear", align_corners=False)[0].T  # (2n, n)
    up = F.pad(up, (0, 0, 3, 3))  # upsampled rows -3 .. 2n+2, zero outside (the padding)
    idx = 2 * torch.arange(n)[:, None] + torch.arange(7)[None]  # padded row of tap k of output o
    return up[idx]


class _UpStem(nn.Module):
    """``conv(interpolate(x, 2x, bilinear))`` for a 7 x 7, stride-2, padding-3 convolution,
    without the upsampled image: away from the border the composition is one 5 x 5, stride-1
    convolution of ``x`` (kernel ``A^T W A`` with `_UP_TAPS` = A), which costs a quarter of the
    upsampled one and skips the resize. The two outermost output rows and columns on each side
    see the upsampling's clamped edge and the convolution's zero padding. There the operator is
    still separable, with per-row (per-column) taps from `_stem_taps`: each border row pair is one
    small convolution of the 4 outermost input rows (kernel 4 x 5, one output row per row of the
    pair, stacked as channels), each border column pair likewise (5 x 4); the four 2 x 2 corners,
    border in both axes, are computed the original way on the 8 x 8 image of the four 4 x 4 input
    corners (a corner's outputs only read its own quadrant). Equal to the original up to float32
    rounding (``tests/policy/test_inference.py``)."""

    def __init__(self, stem: nn.Conv2d) -> None:
        super().__init__()
        assert stem.kernel_size == (7, 7) and stem.stride == (2, 2) and stem.padding == (3, 3)
        self.stem = stem
        a = _UP_TAPS
        w = stem.weight.detach().to(torch.float64)
        k5 = torch.einsum("oikl,kp,lq->oipq", w, a, a).to(torch.float32)
        self.conv5 = nn.Conv2d(stem.in_channels, stem.out_channels, 5, 1, 2, bias=True)
        with torch.no_grad():
            self.conv5.weight.copy_(k5)
            self.conv5.bias.copy_(stem.bias.detach())  # type: ignore[union-attr]
        self._border: dict[tuple[int, int], tuple[torch.Tensor, ...]] = {}

    def _orig(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        return self.stem(F.interpolate(x, size=(2 * h, 2 * w), mode="bilinear", align_corners=False))

    def _kernels(self, h: int, w: int) -> tuple[torch.Tensor, ...]:
        """(top, bottom, left, right) kernels, each the two output rows (columns) of its side
        stacked as output channels: (2 O, C, 4, 5) for rows, (2 O, C, 5, 4) for columns."""
        if (h, w) not in self._border:
            wt = self.stem.weight.detach().to(torch.float64)
            a = _UP_TAPS
            mh, mw = _stem_taps(h), _stem_taps(w)
            rows = [mh[:2, :, :4], mh[h - 2:, :, h - 4:]]  # (2 outputs, 7 taps, 4 inputs)
            cols = [mw[:2, :, :4], mw[w - 2:, :, w - 4:]]
            ks = [torch.einsum("ockl,rki,lq->rociq", wt, v, a) for v in rows]
            ks += [torch.einsum("ockl,kp,rlj->rocpj", wt, a, v) for v in cols]
            self._border[(h, w)] = tuple(k.flatten(0, 1).to(torch.float32) for k in ks)
        return self._border[(h, w)]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        if h < 8 or w < 8:
            return self._orig(x)
        o = self.stem.out_channels
        top, bottom, left, right = self._kernels(h, w)
        bias = self.stem.bias.detach().repeat(2)  # type: ignore[union-attr]
        out = self.conv5(x)
        for k, strip, at in ((top, x[:, :, :4], 0), (bottom, x[:, :, h - 4:], h - 2)):
            y = F.conv2d(strip, k, bias, padding=(0, 2))  # (B, 2 O, 1, W): row r of the pair in block r
            out[:, :, at:at + 2] = y[:, :, 0].unflatten(1, (2, o)).transpose(1, 2)
        for k, strip, at in ((left, x[:, :, :, :4], 0), (right, x[:, :, :, w - 4:], w - 2)):
            y = F.conv2d(strip, k, bias, padding=(2, 0))  # (B, 2 O, H, 1)
            out[:, :, :, at:at + 2] = y[..., 0].unflatten(1, (2, o)).permute(0, 2, 3, 1)
        rows = torch.cat([x[:, :, :4], x[:, :, h - 4:]], dim=2)
        corners = self._orig(torch.cat([rows[..., :4], rows[..., w - 4:]], dim=3))  # (B, O, 8, 8)
        for r0, c0 in ((0, 0), (0, w - 2), (h - 2, 0), (h - 2, w - 2)):
            rr, cc = (0 if r0 == 0 else 6), (0 if c0 == 0 else 6)
            out[:, :, r0:r0 + 2, c0:c0 + 2] = corners[:, :, rr:rr + 2, cc:cc + 2]
        return out


class _Encoder(nn.Module):
    """``ResNetBevEncoder.forward`` with folded BatchNorm (layer4 is never called); a 2x input
    resize and the 7 x 7 stem run as one 5 x 5 convolution (`_UpStem`)."""

    def __init__(self, enc: ResNetBevEncoder, in_px: int | None = None) -> None:
        super().__init__()
        self.resize_to = enc.resize_to
        self.stem = _fold(enc.conv1, enc.bn1)
        self.up_stem = _UpStem(self.stem) if (in_px is not None and enc.resize_to == 2 * in_px) else None
        self.blocks = nn.Sequential(*[_Block(b) for layer in (enc.layer1, enc.layer2, enc.layer3)  # type: ignore[arg-type]
                                      for b in layer])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.contiguous(memory_format=_CL)
        if (self.up_stem is not None and x.shape[0] >= UP_STEM_MIN_BATCH
                and x.shape[-1] * 2 == self.resize_to and x.shape[-2] * 2 == self.resize_to):
            x = self.up_stem(x)
        else:
            if self.resize_to is not None:
                x = F.interpolate(x, size=(self.resize_to, self.resize_to), mode="bilinear", align_corners=False)
            x = self.stem(x)
        # relu and max commute (relu is monotone): pooling first rectifies a quarter of the pixels
        x = F.relu_(F.max_pool2d(x, kernel_size=3, stride=2, padding=1))
        return self.blocks(x)


class _Segmentation(nn.Module):
    def __init__(self, model: ParkingModel) -> None:
        super().__init__()
        sh = model.segmentation_head
        self.side, self.out_px = sh.side, sh.out_px
        self.c5 = copy.deepcopy(sh.c5_conv)
        self.ups = nn.ModuleList([copy.deepcopy(c) for c in (sh.up_conv5, sh.up_conv4, sh.up_conv3)])
        head = sh.segmentation_head
        self.conv3 = _fold(head[0], head[1])  # type: ignore[arg-type]
        self.conv1 = copy.deepcopy(head[3])

    def forward(self, fuse: torch.Tensor) -> torch.Tensor:
        b, _t, d = fuse.shape
        x = fuse.transpose(1, 2).reshape(b, d, self.side, self.side).contiguous(memory_format=_CL)
        x = F.relu_(self.c5(x))
        for conv in self.ups:  # relu(conv(up(x))) == relu(up(conv(x))) for a 1 x 1 conv
            x = F.relu_(F.interpolate(conv(x), scale_factor=2, mode="bilinear", align_corners=False))
        if x.shape[-1] != self.out_px or x.shape[-2] != self.out_px:
            x = F.interpolate(x, size=(self.out_px, self.out_px), mode="bilinear", align_corners=False)
        return self.conv1(F.relu_(self.conv3(x)))


def _post_norm_relu_layers(layer_stack: nn.Module, who: str) -> Any:
    """A copy of a Transformer stack's layers, refused unless they are post-norm with ReLU (what
    the written-out forward passes below compute)."""
    layers: Any = layer_stack.layers  # type: ignore[attr-defined]
    if layers[0].norm_first or layers[0].activation is not F.relu:
        raise ValueError(f"{who} handles the post-norm ReLU layer")
    return copy.deepcopy(layers)


class _TokenEncoder(nn.Module):
    """A post-norm ReLU ``nn.TransformerEncoder`` stack, batch first, written out: one fused
    q/k/v projection, ``scaled_dot_product_attention``, residual + LayerNorm, the feed-forward.
    The same arithmetic as PyTorch's fused inference path (``torch._transformer_encoder_layer_fwd``,
    which the batch-first module takes), about 10 % faster at batch 384 here
    (benchmarks/bench_policy.py) and without the transposes of the sequence-first stack."""

    def __init__(self, layer_stack: nn.Module) -> None:
        super().__init__()
        self.layers = _post_norm_relu_layers(layer_stack, "_TokenEncoder")
        self.heads = self.layers[0].self_attn.num_heads

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, d = x.shape
        h = self.heads
        for lay in self.layers:
            sa = lay.self_attn
            qkv = F.linear(x, sa.in_proj_weight, sa.in_proj_bias).view(b, n, 3, h, d // h).permute(2, 0, 3, 1, 4)
            a = F.scaled_dot_product_attention(qkv[0], qkv[1], qkv[2])  # (B, heads, n, d / heads)
            x = lay.norm1(x + sa.out_proj(a.transpose(1, 2).reshape(b, n, d)))
            x = lay.norm2(x + lay.linear2(F.relu_(lay.linear1(x))))
        return x


class _CachedDecoder(nn.Module):
    """Greedy decoding of a post-norm ``nn.TransformerDecoder`` stack, one position per step."""

    def __init__(self, layer_stack: nn.Module, embedding: nn.Embedding, pos: torch.Tensor, output: nn.Linear) -> None:
        super().__init__()
        self.layers = _post_norm_relu_layers(layer_stack, "_CachedDecoder")
        self.heads = self.layers[0].self_attn.num_heads
        self.d = self.layers[0].self_attn.embed_dim
        self.embedding = copy.deepcopy(embedding)
        self.pos = pos.detach().clone()  # (1, L, d)
        self.output = copy.deepcopy(output)

    def _weights(self) -> list[tuple[torch.Tensor, ...]]:
        """Per layer, the tensors one step reads, sliced once (a step is ~25 small ops at batch 1,
        where a module call or a weight slice costs as much as the arithmetic)."""
        d, out = self.d, []
        for lay in self.layers:
            sa, ca = lay.self_attn, lay.multihead_attn
            out.append((sa.in_proj_weight, sa.in_proj_bias, sa.out_proj.weight, sa.out_proj.bias,
                        ca.in_proj_weight[:d], ca.in_proj_bias[:d], ca.out_proj.weight, ca.out_proj.bias,
                        lay.linear1.weight, lay.linear1.bias, lay.linear2.weight, lay.linear2.bias,
                        lay.norm1.weight, lay.norm1.bias, lay.norm2.weight, lay.norm2.bias,
                        lay.norm3.weight, lay.norm3.bias))
        return out

    def steps(self, memory: torch.Tensor, steps: int) -> Generator[torch.Tensor, torch.Tensor, None]:
        """The decoding loop as a generator: yields the output logits (B, 204) of each position and
        takes the token chosen there (B, 1) by ``send``; so several decoders (an ensemble's members)
        can decode one shared sequence. ``forward`` drives it with the released greedy choice."""
        b, d, h = memory.shape[0], self.d, self.heads
        dh, eps = d // h, self.layers[0].norm1.eps
        weights = self._weights()
        cross = []
        for lay in self.layers:  # the memory's keys and values, once per decision
            w, bias = lay.multihead_attn.in_proj_weight, lay.multihead_attn.in_proj_bias
            kv = F.linear(memory, w[d:], bias[d:]).view(b, -1, 2, h, dh).permute(2, 0, 3, 1, 4)
            cross.append((kv[0], kv[1]))
        # self-attention keys and values of the decoded positions, written in place step by step
        cache = [torch.empty(2, b, h, steps, dh, dtype=memory.dtype) for _ in self.layers]
        seq = torch.full((b, 1), BOS, dtype=torch.long)
        pad_mask: torch.Tensor | None = None  # (B, 1, 1, n) -inf at PAD keys, only once one is decoded
        for step in range(steps):
            x = self.embedding(seq[:, -1:]) + self.pos[:, step:step + 1]  # (B, 1, d)
            for j, (wi, bi, wo, bo, wq, bq, wco, bco, w1, b1, w2, b2, g1, e1, g2, e2, g3, e3) in enumerate(weights):
                qkv = F.linear(x, wi, bi).view(b, 3, h, dh).transpose(0, 1)  # (3, B, heads, d / heads)
                cache[j][:, :, :, step] = qkv[1:]
                if step == 0:  # one key: the softmax is exactly 1, the attention is its value
                    a = qkv[2]
                else:
                    a = F.scaled_dot_product_attention(qkv[0][:, :, None], cache[j][0, :, :, :step + 1],
                                                       cache[j][1, :, :, :step + 1], attn_mask=pad_mask)
                x = F.layer_norm(x + F.linear(a.reshape(b, 1, d), wo, bo), (d,), g1, e1, eps)
                q = F.linear(x, wq, bq).view(b, 1, h, dh).transpose(1, 2)
                a = F.scaled_dot_product_attention(q, *cross[j])
                x = F.layer_norm(x + F.linear(a.transpose(1, 2).reshape(b, 1, d), wco, bco), (d,), g2, e2, eps)
                x = F.layer_norm(x + F.linear(F.relu_(F.linear(x, w1, b1)), w2, b2), (d,), g3, e3, eps)
            nxt = yield self.output(x[:, 0])
            seq = torch.cat([seq, nxt], dim=1)
            if pad_mask is not None or bool((nxt == PAD).any()):
                pad_mask = torch.zeros(seq.shape, dtype=x.dtype).masked_fill(seq == PAD, float("-inf"))[:, None, None]

    def forward(self, memory: torch.Tensor, steps: int) -> torch.Tensor:
        return greedy_decode([self.steps(memory, steps)], memory.shape[0], steps)


def greedy_decode(decoders: list[Generator[torch.Tensor, torch.Tensor, None]], batch: int, steps: int
                  ) -> torch.Tensor:
    """[BOS, t1, ..., t_steps] (B, 1 + steps) decoded greedily by one or more step generators
    (``_CachedDecoder.steps``) sharing one sequence: each token is the argmax of the decoders'
    mean probability (one decoder: its softmax, before the argmax as the released loop, so ties
    after rounding resolve the same way), fed back to every decoder."""
    seq = torch.full((batch, 1), BOS, dtype=torch.long)
    logits = [next(g) for g in decoders]
    for step in range(steps):
        prob = (logits[0].softmax(dim=-1) if len(logits) == 1
                else torch.stack([lg.softmax(dim=-1) for lg in logits]).mean(dim=0))
        nxt = prob.argmax(dim=-1, keepdim=True)
        seq = torch.cat([seq, nxt], dim=1)
        if step + 1 < steps:
            logits = [g.send(nxt) for g in decoders]
    for g in decoders:
        g.close()
    return seq


class FastPredictor(nn.Module):
    """``predict`` of a raster ``ParkingModel`` (eval mode), faster and to float32 rounding the same."""

    def __init__(self, model: ParkingModel) -> None:
        super().__init__()
        if model.cfg.input != "raster":
            raise ValueError("FastPredictor handles the raster (bev_small) configuration")
        self.cfg = cfg = model.cfg
        model = model.eval()
        self.encoder = _Encoder(model.bev_encoder, model.cfg.bev_size_px)
        fusion = model.feature_fusion
        self.pos_embed = fusion.pos_embed.detach().clone()
        self.motion_encoder = copy.deepcopy(fusion.motion_encoder)
        self.tf_encoder = _TokenEncoder(fusion.tf_encoder)
        cp = model.control_predict
        self.decoder = _CachedDecoder(cp.tf_decoder, cp.embedding, cp.pos_embed, cp.output)
        self.segmentation = _Segmentation(model)
        self.motion_mask = torch.tensor([1.0, 1.0, 1.0] if cfg.imu else [1.0, 0.0, 0.0])
        self.eval()
        for p in self.parameters():
            p.requires_grad_(False)

    def encode(self, data: dict[str, torch.Tensor]) -> torch.Tensor:
        cfg = self.cfg
        raster = data["raster"]
        if raster.dim() == 3:
            raster = raster[:, None]
        tgt = target_channel(data["target_point"][:, :2], data.get("target_noise"), cfg.bev_size_px,
                             cfg.bev_res_m, cfg.target_block_m, cfg.target_noise_px_m)
        feat = self.encoder(torch.cat([raster.to(torch.float32), tgt], dim=1))
        b = feat.shape[0]
        tokens = feat.flatten(2).transpose(1, 2)  # (B, T, C)
        motion = self.motion_encoder((data["ego_motion"] * self.motion_mask).reshape(b, 1, 3)).transpose(1, 2)
        x = torch.cat([tokens, motion.expand(-1, -1, 2)], dim=2) + self.pos_embed
        return self.tf_encoder(x)

    @torch.no_grad()
    def predict(self, data: dict[str, torch.Tensor], steps: int = FRAME_TOKENS
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Tokens (B, 1 + steps) and segmentation logits, as ``ParkingModel.predict``."""
        fuse = self.encode(data)
        return self.decoder(fuse, steps), self.segmentation(fuse)
