"""The paper's encoder/decoder: shapes, parameter counts, heads, memory formats."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from polybot.errors import InvalidArgumentError, UnknownNameError
from polybot.learn.models import (
    ACTION_DIM,
    DECODER_HIDDEN_DIM,
    ENCODER_HIDDEN_DIM,
    SHARED_HEAD,
    Z_DIM,
    Decoder,
    Encoder,
    Policy,
    count_parameters,
    flat_feature_dim,
    preprocess_images,
)

ROBOTS = ("widowx", "franka", "sawyer")


def _paper_reference(encoder: Encoder) -> nn.Sequential:
    """The appendix's network in its literal order (conv → ReLU → pool), sharing weights."""
    convs = [m for m in encoder.conv if isinstance(m, nn.Conv2d)]
    layers: list[nn.Module] = []
    for conv, pool in zip(convs, (2, 2, 1)):
        layers += [conv, nn.ReLU(), nn.MaxPool2d(pool, pool)]
    return nn.Sequential(*layers, nn.Flatten(), *encoder.mlp)


def test_encoder_matches_the_papers_table() -> None:
    enc = Encoder()
    convs = [m for m in enc.conv if isinstance(m, nn.Conv2d)]
    assert [c.out_channels for c in convs] == [16, 16, 16]
    assert all(c.kernel_size == (3, 3) and c.stride == (1, 1) and c.padding == (1, 1) for c in convs)
    pools = [m for m in enc.conv if isinstance(m, nn.MaxPool2d)]
    assert [(p.kernel_size, p.stride, p.padding) for p in pools] == [(2, 2, 0), (2, 2, 0)]  # the third is size 1: identity
    assert flat_feature_dim(64) == 16 * 16 * 16


def test_encoder_parameter_count_is_hand_computed() -> None:
    conv = (3 * 9 * 16 + 16) + 2 * (16 * 9 * 16 + 16)  # 448 + 2 × 2320
    mlp = (4096 * ENCODER_HIDDEN_DIM + ENCODER_HIDDEN_DIM) + (ENCODER_HIDDEN_DIM * Z_DIM + Z_DIM)
    assert conv == 5088
    assert count_parameters(Encoder()) == conv + mlp == 1_070_368  # with 256 / 64 MLP widths
    dec = Decoder(ROBOTS, num_tasks=4)
    trunk = (Z_DIM + 4) * DECODER_HIDDEN_DIM + DECODER_HIDDEN_DIM + DECODER_HIDDEN_DIM**2 + DECODER_HIDDEN_DIM
    heads = 3 * (DECODER_HIDDEN_DIM * ACTION_DIM + ACTION_DIM)
    assert count_parameters(dec) == trunk + heads
    assert count_parameters(Decoder(ROBOTS, 4, shared_head=True)) == trunk + heads // 3


def test_shapes_and_pool_relu_order_is_the_papers_function() -> None:
    torch.manual_seed(0)
    enc = Encoder(channels_last=False)
    x = torch.rand(5, 3, 64, 64)
    z = enc(x)
    assert z.shape == (5, Z_DIM)
    torch.testing.assert_close(z, _paper_reference(enc)(x), rtol=0, atol=1e-6)


def test_channels_last_and_uint8_paths_agree() -> None:
    torch.manual_seed(1)
    enc_cl = Encoder(channels_last=True)
    enc_nchw = Encoder(channels_last=False)
    enc_nchw.load_state_dict(enc_cl.state_dict())  # same weights, other memory format
    images = torch.randint(0, 256, (4, 64, 64, 3), dtype=torch.uint8)
    x = preprocess_images(images, channels_last=True)
    assert x.is_contiguous(memory_format=torch.channels_last) and float(x.max()) <= 1.0
    torch.testing.assert_close(enc_cl(x), enc_nchw(preprocess_images(images, channels_last=False)), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(enc_cl(images), enc_cl(x))  # uint8 input is preprocessed inside


def test_large_batches_are_chunked_consistently() -> None:
    torch.manual_seed(2)
    enc = Encoder()
    x = torch.rand(150, 3, 64, 64)
    torch.testing.assert_close(enc(x), torch.cat([enc(x[:64]), enc(x[64:128]), enc(x[128:])]))


def test_mixed_robot_batch_uses_each_rows_head() -> None:
    torch.manual_seed(3)
    policy = Policy(Encoder(), Decoder(ROBOTS, num_tasks=2))
    images = torch.rand(6, 3, 64, 64)
    tasks = torch.tensor([0, 1, 0, 1, 0, 1])
    names = ["widowx", "franka", "sawyer", "sawyer", "franka", "widowx"]
    mixed = policy(images, tasks, names)
    assert mixed.shape == (6, ACTION_DIM)
    for i, name in enumerate(names):
        single = policy(images[i : i + 1], tasks[i : i + 1], name)
        torch.testing.assert_close(mixed[i : i + 1], single, rtol=1e-5, atol=1e-6)
    by_index = policy(images, tasks, torch.tensor([ROBOTS.index(n) for n in names]))
    torch.testing.assert_close(mixed, by_index)
    assert set(policy.decoder.heads) == set(ROBOTS)


def test_task_one_hot_changes_the_output() -> None:
    torch.manual_seed(4)
    policy = Policy(Encoder(), Decoder(ROBOTS, num_tasks=3))
    images = torch.rand(2, 3, 64, 64)
    a = policy(images, torch.tensor([0, 0]), "franka")
    b = policy(images, torch.tensor([2, 2]), "franka")
    assert not torch.allclose(a, b)


def test_shared_head() -> None:
    dec = Decoder(ROBOTS, num_tasks=1, shared_head=True)
    assert list(dec.heads) == [SHARED_HEAD]
    z = torch.rand(3, Z_DIM)
    t = torch.zeros(3, dtype=torch.long)
    torch.testing.assert_close(dec(z, t, "widowx"), dec(z, t, ["sawyer", "franka", "widowx"]))


def test_bad_inputs_are_refused_with_clear_errors() -> None:
    dec = Decoder(ROBOTS, num_tasks=2)
    z = torch.rand(2, Z_DIM)
    with pytest.raises(UnknownNameError, match="valid robots: widowx, franka, sawyer"):
        dec(z, torch.tensor([0, 0]), "ur5")
    with pytest.raises(InvalidArgumentError, match="task indices"):
        dec(z, torch.tensor([0, 2]), "franka")
    with pytest.raises(InvalidArgumentError, match="one robot per sample"):
        dec(z, torch.tensor([0, 0]), torch.tensor([0]))
    with pytest.raises(InvalidArgumentError, match="uint8"):
        preprocess_images(np.zeros((2, 64, 64, 3), dtype=np.float32))
    with pytest.raises(InvalidArgumentError, match="encoder expects"):
        Encoder()(torch.rand(1, 3, 32, 32))
    with pytest.raises(InvalidArgumentError, match="distinct"):
        Decoder(("franka", "franka"), 1)


def test_policy_spec_round_trip() -> None:
    policy = Policy(Encoder(), Decoder(ROBOTS, num_tasks=5, shared_head=True))
    rebuilt = Policy.from_spec(policy.spec())
    rebuilt.load_state_dict(policy.state_dict())
    x = torch.rand(2, 3, 64, 64)
    policy.eval(), rebuilt.eval()
    torch.testing.assert_close(policy(x, torch.tensor([1, 4]), "sawyer"), rebuilt(x, torch.tensor([1, 4]), "sawyer"))
