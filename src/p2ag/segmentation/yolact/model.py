"""The YOLACT network in plain torch.nn (no torchvision): backbone, FPN, protonet, head.

In training mode ``forward`` returns a dict of raw outputs (class logits, box offsets, mask
coefficients, prototypes, semantic-segmentation logits). In eval mode (and in the exported
ONNX graph) it returns ``(loc, conf, coef, proto)``: box offsets (B, A, 4), class
probabilities after softmax (B, A, C+1, background first), tanh coefficients (B, A, k) and
prototypes (B, S/4, S/4, k) after ReLU. Input: float32 (B, 3, S, S) RGB in 0..255; the network
normalises it itself.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from p2ag.segmentation.yolact.config import YolactConfig, input_normalisation


def conv_bn(cin: int, cout: int, k: int = 3, s: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, k, s, k // 2, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, cin: int, planes: int, stride: int = 1):
        super().__init__()
        self.c1 = nn.Conv2d(cin, planes, 3, stride, 1, bias=False)
        self.b1 = nn.BatchNorm2d(planes)
        self.c2 = nn.Conv2d(planes, planes, 3, 1, 1, bias=False)
        self.b2 = nn.BatchNorm2d(planes)
        self.down = None
        if stride != 1 or cin != planes:
            self.down = nn.Sequential(nn.Conv2d(cin, planes, 1, stride, bias=False), nn.BatchNorm2d(planes))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        idt = x if self.down is None else self.down(x)
        y = F.relu(self.b1(self.c1(x)), inplace=True)
        y = self.b2(self.c2(y))
        return F.relu(y + idt, inplace=True)


class Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, cin: int, planes: int, stride: int = 1):
        super().__init__()
        out = planes * 4
        self.c1 = nn.Conv2d(cin, planes, 1, bias=False)
        self.b1 = nn.BatchNorm2d(planes)
        self.c2 = nn.Conv2d(planes, planes, 3, stride, 1, bias=False)
        self.b2 = nn.BatchNorm2d(planes)
        self.c3 = nn.Conv2d(planes, out, 1, bias=False)
        self.b3 = nn.BatchNorm2d(out)
        self.down = None
        if stride != 1 or cin != out:
            self.down = nn.Sequential(nn.Conv2d(cin, out, 1, stride, bias=False), nn.BatchNorm2d(out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        idt = x if self.down is None else self.down(x)
        y = F.relu(self.b1(self.c1(x)), inplace=True)
        y = F.relu(self.b2(self.c2(y)), inplace=True)
        y = self.b3(self.c3(y))
        return F.relu(y + idt, inplace=True)


class ResNet(nn.Module):
    """A ResNet returning C3, C4, C5 (strides 8, 16, 32)."""

    def __init__(self, block: type, layers: list[int], widths: list[int], stem: int = 64, deep_stem: bool = False):
        super().__init__()
        if deep_stem:  # two stride-2 3x3 convs instead of 7x7 + max-pool (cheaper, same stride)
            self.stem = nn.Sequential(conv_bn(3, stem // 2, 3, 2), conv_bn(stem // 2, stem, 3, 2))
        else:
            self.stem = nn.Sequential(nn.Conv2d(3, stem, 7, 2, 3, bias=False), nn.BatchNorm2d(stem), nn.ReLU(inplace=True),
                                      nn.MaxPool2d(3, 2, 1))
        cin = stem
        stages = []
        for i, (n, w) in enumerate(zip(layers, widths)):
            blocks = []
            for j in range(n):
                blocks.append(block(cin, w, 2 if (j == 0 and i > 0) else 1))
                cin = w * block.expansion
            stages.append(nn.Sequential(*blocks))
        self.stages = nn.ModuleList(stages)
        self.out_channels = [w * block.expansion for w in widths[1:]]

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        x = self.stem(x)
        outs = []
        for i, st in enumerate(self.stages):
            x = st(x)
            if i >= 1:
                outs.append(x)
        return outs


class MBConv(nn.Module):
    """EfficientNet-Lite's inverted residual: 1x1 expand, depthwise kxk, 1x1 project; ReLU6, no
    squeeze-excite. Module names follow the ``efficientnet-lite0-pytorch-model`` state dict."""

    def __init__(self, cin: int, cout: int, k: int, stride: int, expand: int):
        super().__init__()
        mid = cin * expand
        self.expand = expand != 1
        if self.expand:
            self._expand_conv = nn.Conv2d(cin, mid, 1, bias=False)
            self._bn0 = nn.BatchNorm2d(mid, eps=1e-3)
        self._depthwise_conv = nn.Conv2d(mid, mid, k, stride, k // 2, groups=mid, bias=False)
        self._bn1 = nn.BatchNorm2d(mid, eps=1e-3)
        self._project_conv = nn.Conv2d(mid, cout, 1, bias=False)
        self._bn2 = nn.BatchNorm2d(cout, eps=1e-3)
        self.skip = stride == 1 and cin == cout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu6(self._bn0(self._expand_conv(x))) if self.expand else x
        y = F.relu6(self._bn1(self._depthwise_conv(y)))
        y = self._bn2(self._project_conv(y))
        return y + x if self.skip else y


# EfficientNet-Lite0 (Tan & Le 2019; the Lite variant: ReLU6, no squeeze-excite, fixed stem):
# per stage (repeats, kernel, stride, expansion, output channels).
LITE0_STAGES = ((1, 3, 1, 1, 16), (2, 3, 2, 6, 24), (2, 5, 2, 6, 40), (3, 3, 2, 6, 80), (3, 5, 1, 6, 112),
                (4, 5, 2, 6, 192), (1, 3, 1, 6, 320))


class EfficientNetLite(nn.Module):
    """EfficientNet-Lite0 without its 1x1 head conv and classifier, returning C3, C4, C5 (strides 8,
    16, 32: the outputs of stages 3, 5 and 7). Symmetric padding k // 2 (what the pretrained weights
    were checked with, see tests/segmentation/yolact/test_yolact_efficientnet.py)."""

    def __init__(self, stages: tuple[tuple[int, int, int, int, int], ...] = LITE0_STAGES, stem: int = 32):
        super().__init__()
        self._conv_stem = nn.Conv2d(3, stem, 3, 2, 1, bias=False)
        self._bn0 = nn.BatchNorm2d(stem, eps=1e-3)
        blocks, taps, cin = [], [], stem
        for i, (n, k, s, e, c) in enumerate(stages):
            for j in range(n):
                blocks.append(MBConv(cin, c, k, s if j == 0 else 1, e))
                cin = c
            if i in (2, 4, 6):
                taps.append(len(blocks) - 1)
        self._blocks = nn.ModuleList(blocks)
        self.taps = taps
        self.out_channels = [stages[i][4] for i in (2, 4, 6)]
        self.frozen = 0
        self.frozen_bn = False

    def freeze(self, blocks: int) -> None:
        """Train nothing of the stem and the first ``blocks`` blocks (their BatchNorms stay in eval
        mode): fine-tuning then skips their backward pass, the costliest part on a CPU."""
        self.frozen = int(blocks)
        for m in self._frozen_modules():
            for p in m.parameters():
                p.requires_grad_(False)
        self.train(self.training)

    def freeze_batchnorm(self) -> None:
        """Keep every BatchNorm's ImageNet statistics (eval mode; scale and shift still train), as
        detectors fine-tuned from ImageNet do when a batch is too small to measure them anew."""
        self.frozen_bn = True
        self.train(self.training)

    def _frozen_modules(self) -> list[nn.Module]:
        return [self._conv_stem, self._bn0, *self._blocks[:self.frozen]] if self.frozen > 0 else []

    def train(self, mode: bool = True) -> "EfficientNetLite":
        super().train(mode)
        for m in self._frozen_modules():
            m.eval()
        if self.frozen_bn:
            for m in self.modules():
                if isinstance(m, nn.BatchNorm2d):
                    m.eval()
        return self

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        x = F.relu6(self._bn0(self._conv_stem(x)))
        outs = []
        for i, b in enumerate(self._blocks):
            x = b(x)
            if i in self.taps:
                outs.append(x)
        return outs


def make_backbone(name: str) -> nn.Module:
    if name == "efficientnet-lite0":
        return EfficientNetLite()
    if name == "resnet50":
        return ResNet(Bottleneck, [3, 4, 6, 3], [64, 128, 256, 512])
    if name == "resnet18":
        return ResNet(BasicBlock, [2, 2, 2, 2], [64, 128, 256, 512])
    if name == "slim":
        return ResNet(BasicBlock, [1, 2, 2, 2], [32, 64, 128, 256], stem=32, deep_stem=True)
    raise ValueError(f"unknown backbone {name}")


class FPN(nn.Module):
    """Feature pyramid P3..P7 from C3..C5 (P6, P7 by stride-2 convs on P5, as in YOLACT)."""

    def __init__(self, in_channels: list[int], ch: int):
        super().__init__()
        self.lat = nn.ModuleList([nn.Conv2d(c, ch, 1) for c in in_channels])
        self.smooth = nn.ModuleList([nn.Conv2d(ch, ch, 3, 1, 1) for _ in in_channels])
        self.down = nn.ModuleList([nn.Conv2d(ch, ch, 3, 2, 1) for _ in range(2)])

    def forward(self, feats: list[torch.Tensor]) -> list[torch.Tensor]:
        x = self.lat[-1](feats[-1])
        lat = [x]
        for i in range(len(feats) - 2, -1, -1):
            f = feats[i]
            x = F.interpolate(x, size=f.shape[-2:], mode="nearest") + self.lat[i](f)
            lat.insert(0, x)
        outs = [F.relu(s(l)) for s, l in zip(self.smooth, lat)]
        p = outs[-1]
        for d in self.down:
            p = d(p)
            outs.append(p)
        return outs


class ProtoNet(nn.Module):
    def __init__(self, cin: int, ch: int, k: int, n_convs: int):
        super().__init__()
        layers: list[nn.Module] = []
        c = cin
        for _ in range(n_convs):
            layers += [nn.Conv2d(c, ch, 3, 1, 1), nn.ReLU(inplace=True)]
            c = ch
        self.pre = nn.Sequential(*layers)
        up_ch = max(ch // 2, 32) if ch <= 128 else ch
        self.post = nn.Sequential(nn.Conv2d(ch, up_ch, 3, 1, 1), nn.ReLU(inplace=True), nn.Conv2d(up_ch, k, 1))

    def forward(self, p3: torch.Tensor) -> torch.Tensor:
        x = self.pre(p3)
        x = F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
        return F.relu(self.post(x))


class PredictionHead(nn.Module):
    """Shared across pyramid levels: class confidences, box offsets and k mask coefficients."""

    def __init__(self, cin: int, ch: int, n_anchors: int, n_classes: int, k: int):
        super().__init__()
        self.na, self.nc, self.k = n_anchors, n_classes, k
        self.upfeature = nn.Sequential(nn.Conv2d(cin, ch, 3, 1, 1), nn.ReLU(inplace=True))
        self.conf = nn.Conv2d(ch, n_anchors * n_classes, 3, 1, 1)
        self.loc = nn.Conv2d(ch, n_anchors * 4, 3, 1, 1)
        self.mask = nn.Conv2d(ch, n_anchors * k, 3, 1, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        b = x.shape[0]
        x = self.upfeature(x)
        conf = self.conf(x).permute(0, 2, 3, 1).reshape(b, -1, self.nc)
        loc = self.loc(x).permute(0, 2, 3, 1).reshape(b, -1, 4)
        coef = torch.tanh(self.mask(x).permute(0, 2, 3, 1).reshape(b, -1, self.k))
        return conf, loc, coef


class Yolact(nn.Module):
    def __init__(self, cfg: YolactConfig):
        super().__init__()
        self.cfg = cfg
        self.backbone = make_backbone(cfg.backbone)
        self.fpn = FPN(self.backbone.out_channels, cfg.fpn_channels)
        self.proto = ProtoNet(cfg.fpn_channels, cfg.proto_channels, cfg.num_prototypes, cfg.proto_convs)
        self.head = PredictionHead(cfg.fpn_channels, cfg.head_channels, len(cfg.aspect_ratios), cfg.num_classes + 1,
                                   cfg.num_prototypes)
        self.semantic = nn.Conv2d(cfg.fpn_channels, cfg.num_classes, 1)
        mean, std = input_normalisation(cfg.backbone)
        self.register_buffer("mean", torch.tensor(mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std).view(1, 3, 1, 1), persistent=False)
        self._init()

    def _init(self) -> None:
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
        for m in self.modules():  # zero-init the last BN of each residual block
            if isinstance(m, BasicBlock):
                nn.init.zeros_(m.b2.weight)
            elif isinstance(m, Bottleneck):
                nn.init.zeros_(m.b3.weight)
        nn.init.normal_(self.head.conf.weight, std=0.01)
        nn.init.normal_(self.head.loc.weight, std=0.01)
        nn.init.normal_(self.head.mask.weight, std=0.01)
        # focal-loss-style prior: background likely at the start (keeps early losses tame)
        with torch.no_grad():
            b = self.head.conf.bias.view(self.head.na, self.head.nc)
            b[:, 0] = 4.0

    def forward(self, x: torch.Tensor):
        x = (x - self.mean) / self.std
        feats = self.fpn(self.backbone(x))
        proto = self.proto(feats[0]).permute(0, 2, 3, 1)  # (B, Hp, Wp, k)
        confs, locs, coefs = [], [], []
        for f in feats:
            c, l, m = self.head(f)
            confs.append(c)
            locs.append(l)
            coefs.append(m)
        conf = torch.cat(confs, 1)
        loc = torch.cat(locs, 1)
        coef = torch.cat(coefs, 1)
        if self.training:
            return {"conf": conf, "loc": loc, "coef": coef, "proto": proto, "seg": self.semantic(feats[0])}
        return loc, F.softmax(conf, -1), coef, proto


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
