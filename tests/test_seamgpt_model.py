"""SeamGPT model: shapes, gradients, exact causality of the hourglass, cached generation, overfitting."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from artuv_bench.models.seamgpt.model import (
    SeamGPT, SeamGPTConfig, coordinate_capacity, legal_next_tokens, sample_condition,
)

SOS, EOS, PAD = 1024, 1025, 1026


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Tiny models run fastest on one thread, and a shared machine punishes OpenMP spinning."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def tiny(**kw) -> SeamGPTConfig:
    base = dict(d_model=32, n_heads=4, blocks=(1, (1, 1, 1), 1), max_len=512, n_vertex_points=16,
                n_edge_points=16, enc_dim=16, enc_heads=2, enc_latents=4, enc_layers=1, n_fourier=2)
    return dataclasses.replace(SeamGPTConfig.small(), **{**base, **kw})


def tiny_model(seed: int = 0, **kw) -> SeamGPT:
    torch.manual_seed(seed)
    return SeamGPT(tiny(**kw)).double()


def random_tokens(B: int, T: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    tok = torch.randint(0, 1024, (B, T), generator=g)
    tok[:, 0] = SOS
    return tok


def random_cond(B: int, N: int = 32, seed: int = 0) -> torch.Tensor:
    return torch.randn(B, N, 7, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)


def test_config_fields_and_validation():
    paper = SeamGPTConfig.paper()
    assert (paper.d_model, paper.n_heads, paper.max_len, paper.n_points) == (1536, 16, 36_864, 61_440)
    assert paper.n_layers == 24 and paper.group == 6
    assert (paper.vocab_size, paper.sos, paper.eos, paper.pad) == (1027, SOS, EOS, PAD)
    with pytest.raises(ValueError):
        dataclasses.replace(paper, eos=1024)
    with pytest.raises(ValueError):
        dataclasses.replace(paper, pad=1027)
    with pytest.raises(ValueError):
        dataclasses.replace(paper, shorten=(3,))  # two hourglass levels need two factors
    plain = dataclasses.replace(tiny(), blocks=3, shorten=())
    assert SeamGPT(plain)(random_tokens(1, 9), random_cond(1).float()).shape == (1, 9, 1027)


def test_paper_config_on_meta_device():
    with torch.device("meta"):
        model = SeamGPT(SeamGPTConfig.paper())
    n = model.num_parameters()
    print(f"\nSeamGPT paper config: {n:,} parameters")
    assert 5e8 < n < 2e9
    assert next(model.parameters()).device.type == "meta"
    assert tiny().num_parameters() == SeamGPT(tiny()).num_parameters()


def test_shapes_small_and_tiny():
    torch.manual_seed(0)
    cfg = SeamGPTConfig.small()
    model = SeamGPT(cfg)
    assert 1e6 < model.num_parameters() < 1e7
    cond = torch.randn(1, cfg.n_points, 7)
    lat = model.encode(cond)
    assert lat.shape == (1, cfg.enc_latents, cfg.enc_dim)
    assert model.decode(random_tokens(1, 50), lat).shape == (1, 50, 1027)

    model = tiny_model()
    tok = random_tokens(2, 38)
    logits = model(tok, random_cond(2))
    assert logits.shape == (2, 38, 1027) and torch.isfinite(logits).all()
    assert not torch.allclose(logits, model(tok, random_cond(2, seed=1)))  # the condition is read


def test_gradients_reach_every_parameter():
    model = tiny_model()
    tok = random_tokens(2, 40)
    tok[0, 26], tok[0, 27:] = EOS, PAD
    model.loss(tok, random_cond(2)).backward()
    for name, p in model.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_loss_ignores_padding():
    model = tiny_model()
    cond = random_cond(2)
    short = random_tokens(1, 14, seed=1)
    short[0, -1] = EOS
    batch = random_tokens(2, 26, seed=2)
    batch[:1, :14], batch[0, 14:] = short, PAD
    # per-row loss of the padded row equals the loss of the row alone
    logits = model(batch, cond)
    row = torch.nn.functional.cross_entropy(logits[0, :13], batch[0, 1:14])
    torch.testing.assert_close(row, model.loss(short, cond[:1]), rtol=1e-12, atol=1e-12)
    # junk after the end, masked out, reads as PAD
    junk = batch.clone()
    junk[0, 14:] = 7
    mask = torch.ones_like(batch, dtype=torch.bool)
    mask[0, 14:] = False
    torch.testing.assert_close(model.loss(junk, cond, mask), model.loss(batch, cond))
    with pytest.raises(ValueError):
        model(batch, cond, ~mask)  # left padding


def dependence(model: SeamGPT, lat: torch.Tensor, tok: torch.Tensor) -> torch.Tensor:
    """``dep[j, i]``: changing token ``j`` changes logit row ``i`` at all (bitwise comparison)."""
    base = model.decode(tok, lat)
    T = tok.shape[1]
    g = torch.Generator().manual_seed(3)
    dep = torch.zeros(T, T, dtype=torch.bool)
    for j in range(T):
        changed = tok.clone()
        changed[:, j] = (tok[:, j] + torch.randint(1, 1000, (tok.shape[0],), generator=g)) % 1024
        dep[j] = (model.decode(changed, lat) != base).any(dim=2).any(dim=0)
    return dep


def switch_off_attention(stack) -> None:
    for layer in stack.layers:
        torch.nn.init.zeros_(layer.attn.out.weight)
        torch.nn.init.zeros_(layer.attn.out.bias)


@torch.no_grad()
def test_decoder_is_causal_across_group_boundaries():
    """38 tokens (padded to 42 inside): every slot of vertices and segments, the SOS group, the tail."""
    model = tiny_model(seed=1)
    lat = model.encode(random_cond(2))
    tok = random_tokens(2, 38)
    T = tok.shape[1]
    j, i = torch.meshgrid(torch.arange(T), torch.arange(T), indexing="ij")
    # the full hourglass: a token reaches exactly its own and all later positions
    assert torch.equal(dependence(model, lat, tok), j <= i)
    # with self-attention off at full rate, position i sees earlier tokens only through the
    # level-1 group i // 3, which ends at token 3 (i // 3): the shift-and-pool is exactly aligned
    hg = model.decoder
    switch_off_attention(hg.pre)
    switch_off_attention(hg.post)
    assert torch.equal(dependence(model, lat, tok), (j == i) | (j <= 3 * (i // 3)))
    # with level 1 off too: the own vertex group [3m-2, 3m] (m = i // 3) and level-2 group m // 2,
    # which ends at token 6 (m // 2), the end of the last complete segment
    switch_off_attention(hg.inner.pre)
    switch_off_attention(hg.inner.post)
    m = i // 3
    expect = (j == i) | ((3 * m - 2 <= j) & (j <= 3 * m)) | (j <= 6 * (m // 2))
    assert torch.equal(dependence(model, lat, tok), expect)


def naive_greedy(model: SeamGPT, cond: torch.Tensor, max_len: int) -> torch.Tensor:
    """Greedy decoding with a full forward pass per token (no caches)."""
    cfg = model.cfg
    lat = model.encode(cond)
    cap = coordinate_capacity(max_len)
    seq = torch.full((cond.shape[0], 1), SOS)
    done = torch.zeros(cond.shape[0], dtype=torch.bool)
    for n in range(cap + 1):
        logits = model.decode(seq, lat)[:, -1]
        logits = logits.masked_fill(~legal_next_tokens(n, cap, cfg), float("-inf"))
        nxt = torch.where(done, PAD, logits.argmax(-1))
        done |= nxt == EOS
        seq = torch.cat([seq, nxt[:, None]], dim=1)
        if done.all():
            break
    return seq


@torch.no_grad()
def test_cached_generation_equals_uncached_greedy():
    model = tiny_model(seed=2)
    cond = random_cond(2, seed=4)
    # 1) EOS made unlikely: every step up to the forced EOS (36 coordinates = 6 level-2 groups)
    model.head.bias[EOS] = -50.0
    tokens, logits = model.generate(cond, max_len=40, temperature=0, return_logits=True)
    assert tokens.shape == (2, 38) and (tokens[:, -1] == EOS).all()
    assert torch.equal(tokens, naive_greedy(model, cond, 40))
    torch.testing.assert_close(logits, model.decode(tokens, model.encode(cond))[:, :-1],
                               rtol=0, atol=1e-10)
    # 2) rows that end at different segment boundaries (finished rows get PAD): with a constant EOS
    #    logit b, a row ends at the first boundary whose best coordinate logit is below b
    best = logits[:, ::6, :1024].max(dim=2).values  # (2, 7): boundaries after 0, 6, .., 36 coordinates

    def ends(b: float) -> list[int]:  # coordinates before EOS, per row
        return [6 * next((s for s in range(7) if row[s] < b), 6) for row in best.tolist()]

    b = next(v + 1e-6 for v in sorted(best.flatten().tolist()) if len(set(ends(v + 1e-6))) == 2)
    model.head.weight[EOS] = 0.0
    model.head.bias[EOS] = b
    tokens = model.generate(cond, max_len=40, temperature=0)
    assert torch.equal(tokens, naive_greedy(model, cond, 40))
    assert [row.index(EOS) - 1 for row in tokens.tolist()] == ends(b)
    assert (tokens == PAD).any()


def check_legal(row: list[int], max_len: int) -> None:
    assert row[0] == SOS and len(row) <= max_len
    end = row.index(EOS)
    assert all(t == PAD for t in row[end + 1:])
    coords = row[1:end]
    assert len(coords) % 6 == 0 and all(0 <= t < 1024 for t in coords)


@torch.no_grad()
def test_sampling_is_legal_and_reproducible():
    model = tiny_model(seed=3)
    cond = random_cond(3, seed=5)
    a = model.generate(cond, max_len=26, temperature=1.0, top_k=50, seed=7)
    b = model.generate(cond, max_len=26, temperature=1.0, top_k=50, seed=7)
    assert torch.equal(a, b)
    for row in a.tolist():
        check_legal(row, 26)
    assert legal_next_tokens(24, 24, model.cfg).nonzero().flatten().tolist() == [EOS]
    assert legal_next_tokens(5, 24, model.cfg)[:1024].all() and not legal_next_tokens(5, 24, model.cfg)[1024:].any()


def synthetic_seams(n_segments: int, seed: int = 0) -> list[int]:
    """A token sequence shaped like tokens.py's: endpoints by (y, z, x) in a segment, segments ascending."""
    P = np.random.default_rng(seed).integers(0, 1024, size=(n_segments, 2, 3))

    def key(p):
        return (p[1], p[2], p[0])

    segs = sorted(tuple(sorted((tuple(a), tuple(b)), key=key)) for a, b in P.tolist())
    return [SOS] + [c for s in segs for v in s for c in v] + [EOS]


def test_tiny_model_overfits_one_mesh_of_seams():
    seq = synthetic_seams(60)
    assert len(seq) == 362
    torch.manual_seed(0)
    model = SeamGPT(tiny(d_model=48))
    tok = torch.tensor([seq])
    cond = random_cond(1).float()
    opt = torch.optim.Adam(model.parameters(), lr=5e-3)
    for _ in range(200):
        loss = model.loss(tok, cond)
        if loss.item() < 0.02:
            break
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < 0.05
    assert torch.equal(model.generate(cond, max_len=400, temperature=0), tok)


def two_triangles():
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.5]], dtype=np.float64)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    return V, F


def test_sample_condition():
    V, F = two_triangles()
    a = sample_condition(V, F, 10, 50, np.random.default_rng(0))
    b = sample_condition(V, F, 10, 50, np.random.default_rng(0))
    assert a.dtype == np.float32 and a.shape == (60, 7) and np.array_equal(a, b)
    assert (a[:10, 6] == 0).all() and (a[10:, 6] == 1).all()
    np.testing.assert_allclose(np.linalg.norm(a[:, 3:6], axis=1), 1, atol=1e-6)
    # every vertex is taken when there are more samples than vertices
    assert {tuple(p) for p in a[:10, :3].astype(np.float64)} == {tuple(v) for v in V}
    # edge samples lie on one of the 5 edges
    E = np.array([[0, 1], [1, 2], [0, 2], [2, 3], [0, 3]])
    p, A, B = a[10:, None, :3], V[E[:, 0]][None], V[E[:, 1]][None]
    t = np.clip(((p - A) * (B - A)).sum(-1) / ((B - A) ** 2).sum(-1), 0, 1)
    dist = np.linalg.norm(p - (A + t[..., None] * (B - A)), axis=-1).min(axis=1)
    assert dist.max() < 1e-6
    # fewer samples than vertices: distinct vertices
    c = sample_condition(V, F, 3, 0, np.random.default_rng(1))
    assert len({tuple(p) for p in c[:, :3]}) == 3
