"""The configuration of a YOLACT network: backbone, sizes, classes and anchors."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from p2ag.errors import InputError

# Per-backbone defaults: FPN channels, prototype count k, protonet width, head width.
BACKBONES: dict[str, dict[str, int]] = {
    # The paper's configuration (ResNet-50 + FPN, 256 channels, k = 32), meant for 550 px.
    "resnet50": {"fpn": 256, "k": 32, "proto": 256, "head": 256, "proto_convs": 3},
    "resnet18": {"fpn": 128, "k": 32, "proto": 128, "head": 128, "proto_convs": 3},
    # A CPU-sized network: a narrow ResNet-like backbone with slim heads and protonet.
    "slim": {"fpn": 64, "k": 16, "proto": 64, "head": 64, "proto_convs": 2},
    # EfficientNet-Lite0 (ImageNet weights with --pretrained) under the slim heads and protonet.
    "efficientnet-lite0": {"fpn": 64, "k": 16, "proto": 64, "head": 64, "proto_convs": 2},
}

# Anchor scales of the paper at 550 px (one scale per level P3..P7), scaled to the input size.
PAPER_SCALES_550 = (24.0, 48.0, 96.0, 192.0, 384.0)
ASPECT_RATIOS = (1.0, 0.5, 2.0)
STRIDES = (8, 16, 32, 64, 128)
MEAN_RGB = (123.68, 116.78, 103.94)
STD_RGB = (58.40, 57.12, 57.38)
# EfficientNet-Lite was trained on (x - 127) / 128 (TensorFlow's lite preprocessing).
LITE_MEAN_RGB = (127.0, 127.0, 127.0)
LITE_STD_RGB = (128.0, 128.0, 128.0)


def input_normalisation(backbone: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(mean, std) of RGB 0..255 that the backbone's network subtracts and divides by in its graph."""
    if backbone.startswith("efficientnet-lite"):
        return LITE_MEAN_RGB, LITE_STD_RGB
    return MEAN_RGB, STD_RGB


@dataclass
class YolactConfig:
    backbone: str = "slim"
    size: int = 384
    class_names: list[str] = field(default_factory=lambda: ["tomato"])
    fpn_channels: int = 0  # 0: the backbone's default
    num_prototypes: int = 0
    proto_channels: int = 0
    head_channels: int = 0
    proto_convs: int = 0
    aspect_ratios: tuple[float, ...] = ASPECT_RATIOS
    pos_iou: float = 0.5
    neg_iou: float = 0.4

    def __post_init__(self) -> None:
        if self.backbone not in BACKBONES:
            raise InputError(f"unknown backbone '{self.backbone}' (choose from: {', '.join(BACKBONES)})")
        if int(self.size) != self.size or not 128 <= self.size <= 1024:
            raise InputError(f"input size must be a whole number of pixels between 128 and 1024, got {self.size}")
        self.size = int(self.size)
        d = BACKBONES[self.backbone]
        if not self.fpn_channels:
            self.fpn_channels = d["fpn"]
        if not self.num_prototypes:
            self.num_prototypes = d["k"]
        if not self.proto_channels:
            self.proto_channels = d["proto"]
        if not self.head_channels:
            self.head_channels = d["head"]
        if not self.proto_convs:
            self.proto_convs = d["proto_convs"]
        self.aspect_ratios = tuple(float(a) for a in self.aspect_ratios)
        self.class_names = list(self.class_names)

    @property
    def num_classes(self) -> int:
        """Foreground classes (the network predicts one more: background, index 0)."""
        return len(self.class_names)

    @property
    def scales(self) -> tuple[float, ...]:
        return tuple(s * self.size / 550.0 for s in PAPER_SCALES_550)

    @property
    def feature_sizes(self) -> tuple[int, ...]:
        out = []
        s = self.size
        for _ in range(3):  # stride 8: three halvings, each ceil(s / 2) like a padded stride-2 conv
            s = (s + 1) // 2
        for _ in STRIDES:
            out.append(s)
            s = (s + 1) // 2  # a 3x3 conv of stride 2, padding 1 gives ceil(s / 2)
        return tuple(out)

    @property
    def proto_size(self) -> int:
        return 2 * self.feature_sizes[0]

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["aspect_ratios"] = list(self.aspect_ratios)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "YolactConfig":
        if not isinstance(d, dict):
            raise TypeError("config must be an object")
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        for k, v in known.items():
            default = getattr(cls, k, None) if k not in ("class_names", "aspect_ratios") else None
            if isinstance(default, bool) or isinstance(v, bool):
                continue
            if isinstance(default, int) and not (isinstance(v, int) and 0 <= v <= 4096):
                raise ValueError(f"'{k}' must be an integer in 0..4096, got {v!r}")
            if isinstance(default, float) and not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(f"'{k}' must be a number in [0, 1], got {v!r}")
        names = known.get("class_names", ["tomato"])
        if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
            raise ValueError("'class_names' must be a non-empty list of names")
        ratios = known.get("aspect_ratios", ASPECT_RATIOS)
        if not (isinstance(ratios, (list, tuple)) and ratios and all(isinstance(r, (int, float)) and 0.05 <= r <= 20 for r in ratios)):
            raise ValueError("'aspect_ratios' must be a list of numbers in [0.05, 20]")
        if not 32 <= known.get("size", 384) <= 2048:
            raise ValueError("'size' must be 32..2048 pixels")
        return cls(**known)

#: The ONNX metadata entry that holds a p2ag YOLACT model's config and thresholds.
METADATA_KEY = "p2ag.yolact"
