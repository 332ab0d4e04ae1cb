"""The networks of the agents: convolutional backbones, the dueling Q-network and the frame classifier.

Every network takes frames as uint8 [N, C, H, W] (C = history frames, current first) and scales them to
[0, 1] itself, so that observations and replay batches stay uint8 until they reach the network.
"""

from __future__ import annotations

from enum import StrEnum

import torch
from torch import nn

from sacrum_train.errors import TrainConfigError

__all__ = [
    "Backbone",
    "DuelingQNetwork",
    "FeatureExtractor",
    "FrameClassifier",
    "ResNet18",
    "SmallCNN",
    "count_parameters",
    "make_backbone",
]


class Backbone(StrEnum):
    """The feature extractors to choose from."""

    SMALL = "small"
    """A three-layer CNN for CPUs (NatureCNN-like), for any image from 32x32 up."""
    RESNET18 = "resnet18"
    """The paper's ResNet18 without batch-norm and without the final average pooling."""


def scale_frames(frames: torch.Tensor) -> torch.Tensor:
    """uint8 frames in [0, 255] as float32 in [0, 1]; a floating tensor is taken as already scaled.

    Floating input is accepted so that gradients with respect to the image (saliency maps) can be taken.
    """
    if frames.dtype == torch.uint8:
        return frames.float() / 255
    if frames.is_floating_point():
        return frames
    raise TypeError(f"Frames must be uint8 (or float in [0, 1]); got {frames.dtype}.")


class FeatureExtractor(nn.Module):
    """Base of the backbones: frames [N, C, H, W] (uint8) -> features [N, feature_dim] (float32).

    Attributes:
        feature_dim: D, the width of the feature vector.
        in_channels: C, the number of frames it expects.
    """

    feature_dim: int
    in_channels: int


class SmallCNN(FeatureExtractor):
    """Three convolutions (32 8x8/4, 64 4x4/2, 64 3x3/1, padded) and a linear layer to 256, ReLU after each.

    Padding lets 32x32 images through (-> 4x4 maps). A map larger than 15x15 (from about 128x128 on) is
    average-pooled by an integer factor to between 8 and 15 per side, so that the linear layer stays near
    1 M weights at 272x258 instead of 18 M.

    Args:
        in_channels: C, frames per observation.
        image_size: (H, W) of the frames.
    """

    def __init__(self, in_channels: int, image_size: tuple[int, int]) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.feature_dim = 256
        self.convs = nn.Sequential(
            nn.Conv2d(in_channels, 32, 8, stride=4, padding=2),
            nn.ReLU(),
            nn.Conv2d(32, 64, 4, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=1, padding=1),
            nn.ReLU(),
        )
        with torch.no_grad():
            _, _, height, width = self.convs(torch.zeros(1, in_channels, *image_size)).shape
        factor = (max(1, height // 8), max(1, width // 8))
        self.pool = nn.AvgPool2d(factor) if factor != (1, 1) else nn.Identity()
        flat = 64 * (height // factor[0]) * (width // factor[1])
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(flat, self.feature_dim), nn.ReLU())
        _init_relu_layers(self)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        """Features [N, 256] of frames [N, C, H, W]."""
        return self.head(self.pool(self.convs(scale_frames(frames))))  # type: ignore[no-any-return]


class _BasicBlock(nn.Module):
    """Two 3x3 convolutions with a shortcut (a 1x1 convolution when the shape changes), no batch-norm."""

    def __init__(self, in_channels: int, out_channels: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, out_channels, 3, stride=stride, padding=1)
        self.conv2 = nn.Conv2d(out_channels, out_channels, 3, padding=1)
        self.shortcut: nn.Module = nn.Identity()
        if stride != 1 or in_channels != out_channels:
            self.shortcut = nn.Conv2d(in_channels, out_channels, 1, stride=stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.conv2(torch.relu(self.conv1(x))) + self.shortcut(x))


class ResNet18(FeatureExtractor):
    """ResNet18 as in the authors' TF1 model: no batch-norm, no global pooling, flatten -> linear 512 + ReLU.

    7x7/2 convolution to 64 channels, 3x3/2 max-pooling, four stages of two basic blocks (64, 128, 256, 512
    channels; stride 2 from the second stage on). At 272x258 the last map is 9x9x512, so the linear layer
    has 21 M of the 32 M weights. Without batch-norm, the last convolution of each residual branch starts at
    zero (each block starts as its shortcut), which keeps activations from growing block by block.

    Args:
        in_channels: C, frames per observation.
        image_size: (H, W) of the frames.
    """

    def __init__(self, in_channels: int, image_size: tuple[int, int]) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.feature_dim = 512
        layers: list[nn.Module] = [
            nn.Conv2d(in_channels, 64, 7, stride=2, padding=3),
            nn.ReLU(),
            nn.MaxPool2d(3, stride=2, padding=1),
        ]
        channels = 64
        for stage, width in enumerate((64, 128, 256, 512)):
            layers += [_BasicBlock(channels, width, 1 if stage == 0 else 2), _BasicBlock(width, width, 1)]
            channels = width
        self.convs = nn.Sequential(*layers)
        with torch.no_grad():
            flat = self.convs(torch.zeros(1, in_channels, *image_size)).flatten(1).shape[1]
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(flat, self.feature_dim), nn.ReLU())
        _init_relu_layers(self)
        for module in self.modules():
            if isinstance(module, _BasicBlock):
                nn.init.zeros_(module.conv2.weight)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        """Features [N, 512] of frames [N, C, H, W]."""
        return self.head(self.convs(scale_frames(frames)))  # type: ignore[no-any-return]


def _init_relu_layers(module: nn.Module) -> None:
    """Kaiming-normal weights (fan-in, ReLU gain) and zero biases for every convolution and linear layer."""
    for layer in module.modules():
        if isinstance(layer, nn.Conv2d | nn.Linear):
            nn.init.kaiming_normal_(layer.weight, nonlinearity="relu")
            if layer.bias is not None:
                nn.init.zeros_(layer.bias)


def make_backbone(kind: Backbone | str, in_channels: int, image_size: tuple[int, int]) -> FeatureExtractor:
    """Build a feature extractor.

    Args:
        kind: Which backbone.
        in_channels: C, frames per observation (1 for a single frame).
        image_size: (H, W) of the frames.

    Returns:
        A module mapping frames [N, C, H, W] (uint8) to features [N, feature_dim].
    """
    try:
        backbone = Backbone(kind)
    except ValueError:
        raise TrainConfigError(
            f"Unknown backbone {kind!r}; choose one of {[b.value for b in Backbone]}."
        ) from None
    if in_channels < 1:
        raise TrainConfigError(f"A backbone needs at least one input channel; got {in_channels}.")
    if backbone is Backbone.SMALL:
        return SmallCNN(in_channels, image_size)
    return ResNet18(in_channels, image_size)


class DuelingQNetwork(nn.Module):
    """Q(s, a) = V(s) + A(s, a) - mean_a A(s, a), with the action history in the advantage stream only.

    V is an MLP [64, 64] -> 1 on the features; A is one linear layer on [features, action history one-hot],
    as in the authors' fork.

    Args:
        backbone: Feature extractor over the frame history.
        n_actions: Number of actions.
        action_memory_dim: Width of the action history input, M * n_actions (0 without memory).
    """

    def __init__(self, backbone: FeatureExtractor, n_actions: int, action_memory_dim: int) -> None:
        super().__init__()
        self.backbone = backbone
        self.n_actions = n_actions
        self.action_memory_dim = action_memory_dim
        dim = backbone.feature_dim
        self.value = nn.Sequential(
            nn.Linear(dim, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, 1)
        )
        self.advantage = nn.Linear(dim + action_memory_dim, n_actions)

    def value_and_advantage(
        self, frames: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The two streams before they are combined.

        Args:
            frames: uint8 [N, F, H, W], current frame first.
            actions: float32 [N, action_memory_dim], one-hot previous actions, most recent first.

        Returns:
            V [N] and A [N, n_actions] (A not centred).
        """
        if actions.shape != (frames.shape[0], self.action_memory_dim):
            raise ValueError(
                f"Action history of shape {tuple(actions.shape)} given; expected ({frames.shape[0]}, "
                f"{self.action_memory_dim})."
            )
        features = self.backbone(frames)
        advantage = self.advantage(torch.cat([features, actions.to(features.dtype)], dim=1))
        return self.value(features).squeeze(1), advantage

    def forward(self, frames: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q-values [N, n_actions] of frames uint8 [N, F, H, W] and the action history [N, M*n_actions]."""
        value, advantage = self.value_and_advantage(frames, actions)
        return value.unsqueeze(1) + advantage - advantage.mean(dim=1, keepdim=True)


class FrameClassifier(nn.Module):
    """Logits of one frame: the stop classifier (2 classes) or the supervised action baseline (5 classes).

    Args:
        backbone: Feature extractor built with one input channel.
        n_classes: Number of classes.
    """

    def __init__(self, backbone: FeatureExtractor, n_classes: int) -> None:
        super().__init__()
        if backbone.in_channels != 1:
            raise TrainConfigError(
                f"A frame classifier reads one frame; the backbone has {backbone.in_channels}."
            )
        self.backbone = backbone
        self.classify = nn.Linear(backbone.feature_dim, n_classes)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        """Logits [N, n_classes] of frames uint8 [N, 1, H, W]."""
        return self.classify(self.backbone(frames))  # type: ignore[no-any-return]


def count_parameters(module: nn.Module) -> int:
    """Number of scalar parameters (trainable or not) in a module."""
    return sum(parameter.numel() for parameter in module.parameters())
