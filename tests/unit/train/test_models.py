"""Backbones and heads: shapes at the CPU and the paper sizes, the dueling identity, the action stream."""

from __future__ import annotations

import pytest
import torch

from sacrum_train.errors import TrainConfigError
from sacrum_train.models import (
    Backbone,
    DuelingQNetwork,
    FrameClassifier,
    count_parameters,
    make_backbone,
)

N_ACTIONS = 5
MEMORY = 5


def _frames(count: int, channels: int, size: tuple[int, int], seed: int = 0) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    return torch.randint(0, 256, (count, channels, *size), dtype=torch.uint8, generator=generator)


def _action_history(count: int, seed: int = 0) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    previous = torch.randint(0, N_ACTIONS, (count, MEMORY), generator=generator)
    return torch.nn.functional.one_hot(previous, N_ACTIONS).float().flatten(1)


def _q_network(kind: Backbone = Backbone.SMALL, seed: int = 0) -> DuelingQNetwork:
    torch.manual_seed(seed)
    return DuelingQNetwork(make_backbone(kind, 3, (64, 64)), N_ACTIONS, MEMORY * N_ACTIONS)


@pytest.mark.parametrize(
    ("kind", "size", "count", "dim"),
    [
        (Backbone.SMALL, (32, 32), 4, 256),
        (Backbone.SMALL, (64, 64), 4, 256),
        (Backbone.SMALL, (272, 258), 2, 256),
        (Backbone.RESNET18, (64, 64), 4, 512),
        (Backbone.RESNET18, (272, 258), 1, 512),
    ],
)
def test_backbone_features_have_the_declared_width(
    kind: Backbone, size: tuple[int, int], count: int, dim: int
) -> None:
    backbone = make_backbone(kind, 3, size)
    with torch.no_grad():
        features = backbone(_frames(count, 3, size))
    assert backbone.feature_dim == dim
    assert features.shape == (count, dim)
    assert features.dtype == torch.float32
    assert torch.isfinite(features).all()


def test_resnet18_at_the_paper_size_flattens_9x9x512() -> None:
    backbone = make_backbone("resnet18", 3, (272, 258))
    linear = [module for module in backbone.modules() if isinstance(module, torch.nn.Linear)]
    assert [layer.in_features for layer in linear] == [9 * 9 * 512]
    assert 31_000_000 < count_parameters(backbone) < 33_000_000


def test_small_backbone_stays_small_at_the_paper_size() -> None:
    assert count_parameters(make_backbone(Backbone.SMALL, 3, (272, 258))) < 1_200_000


def test_q_values_are_value_plus_centred_advantage() -> None:
    network = _q_network()
    frames, actions = _frames(6, 3, (64, 64)), _action_history(6)
    with torch.no_grad():
        q = network(frames, actions)
        value, advantage = network.value_and_advantage(frames, actions)
    assert q.shape == (6, N_ACTIONS)
    assert value.shape == (6,)
    assert advantage.shape == (6, N_ACTIONS)
    residual = q - value[:, None] - (advantage - advantage.mean(dim=1, keepdim=True))
    torch.testing.assert_close(residual, torch.zeros_like(residual), atol=1e-6, rtol=0)


def test_action_history_moves_the_advantage_but_not_the_value() -> None:
    network = _q_network()
    frames = _frames(4, 3, (64, 64)).repeat(2, 1, 1, 1)
    actions = torch.cat([_action_history(4, seed=1), _action_history(4, seed=2)])
    with torch.no_grad():
        q = network(frames, actions)
        value, _ = network.value_and_advantage(frames, actions)
    assert not torch.allclose(q[:4], q[4:])
    torch.testing.assert_close(value[:4], value[4:])
    with torch.no_grad():
        no_memory = network(frames, torch.zeros_like(actions))
    assert not torch.allclose(no_memory, q)


def test_networks_without_action_memory_take_an_empty_history() -> None:
    torch.manual_seed(0)
    network = DuelingQNetwork(make_backbone(Backbone.SMALL, 1, (32, 32)), 4, 0)
    assert network(_frames(3, 1, (32, 32)), torch.zeros(3, 0)).shape == (3, 4)
    with pytest.raises(ValueError, match=r"expected \(3, 0\)"):
        network(_frames(3, 1, (32, 32)), torch.zeros(3, 5))


def test_frames_are_scaled_from_uint8_and_other_integers_refused() -> None:
    network = _q_network()
    frames, actions = _frames(2, 3, (64, 64)), _action_history(2)
    with torch.no_grad():
        from_uint8 = network(frames, actions)
        from_float = network(frames.float() / 255, actions)
    torch.testing.assert_close(from_uint8, from_float)
    with pytest.raises(TypeError, match="uint8"):
        network(frames.long(), actions)


def test_same_seed_gives_the_same_network_and_outputs() -> None:
    frames, actions = _frames(3, 3, (64, 64)), _action_history(3)
    outputs = []
    for _ in range(2):
        with torch.no_grad():
            outputs.append(_q_network(Backbone.RESNET18, seed=4)(frames, actions))
    torch.testing.assert_close(outputs[0], outputs[1], atol=0, rtol=0)
    with torch.no_grad():
        other = _q_network(Backbone.RESNET18, seed=5)(frames, actions)
    assert not torch.allclose(outputs[0], other)


@pytest.mark.parametrize("n_classes", [2, 5])
def test_frame_classifier_gives_logits_per_frame(n_classes: int) -> None:
    classifier = FrameClassifier(make_backbone(Backbone.SMALL, 1, (64, 64)), n_classes)
    logits = classifier(_frames(7, 1, (64, 64)))
    assert logits.shape == (7, n_classes)
    logits.sum().backward()
    assert all(parameter.grad is not None for parameter in classifier.parameters())


def test_bad_backbone_choices_are_named() -> None:
    with pytest.raises(TrainConfigError, match=r"Unknown backbone 'densenet'.*'small', 'resnet18'"):
        make_backbone("densenet", 1, (64, 64))
    with pytest.raises(TrainConfigError, match="reads one frame"):
        FrameClassifier(make_backbone(Backbone.SMALL, 3, (64, 64)), 2)
