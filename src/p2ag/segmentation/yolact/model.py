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

from p2ag.segmentation.yolact.config import MEAN_RGB, STD_RGB, YolactConfig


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


def make_backbone(name: str) -> ResNet:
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
        self.register_buffer("mean", torch.tensor(MEAN_RGB).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(STD_RGB).view(1, 3, 1, 1), persistent=False)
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
