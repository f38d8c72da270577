"""The CNMP (conditional neural movement primitive) as a batched torch module and a Pyro model.

One network per primitive type, after Seker et al. (RSS 2019): an encoder MLP h over
observations (phase t, Δθ) gives r_i = h(t_i, Δθ_i); the representation is the mean
r = (1/n) Σ r_i over the observed points; a query network g(r, t_q) gives, per joint, a mean
and σ = softplus(·). The phase enters both networks as [t, sin 2πkt, cos 2πkt (k = 1..K)]
(Fourier features, Tancik et al. 2020): a ReLU MLP of the bare scalar t is too smooth to
learn a 10–15-cycle shake in a few thousand steps (spectral bias); K = 0 gives the original
scalar input. Several independent networks (one per type, or per type and
cross-validation fold) are stored as *one* module whose weights carry a leading model axis
``M``, so training all types of a library is one batched loop, not ``M`` small ones.

What the network predicts (cnmp.md §1.7: a residual over a deterministic interpolant plus
the test-time conditioning set in training is what generalises from five demonstrations):

    Δθ(t) | endpoint e  ~  N( e·s(t) + c·w(t)·μ_net(t),  (c·(w(t)·σ_net(t) + σ_floor))² )

with s the minimum-jerk profile 10t³ − 15t⁴ + 6t⁵, w(t) = 1 − |1 − 2t|^p a window that is
0 at both ends, c the per-joint target scale of the type, and σ_net = softplus(raw). The mean
therefore starts at exactly 0 and ends at exactly e, whatever the network learnt.

The Pyro model registers the network with ``pyro.module`` and observes the scaled residual
targets with ``pyro.sample(..., obs=...)`` under plates over models, batch and targets; with
the empty :func:`guide`, Pyro's SVI with ``Trace_ELBO`` is maximum likelihood of eq. (1). A
latent-variable neural process is the same model with a ``pyro.sample("z", ...)`` site and a
guide q(z | context ∪ targets).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import pyro
import pyro.distributions as dist
import torch
from torch import nn
from torch.nn import functional as F

__all__ = ["CNMP", "BatchedLinear", "guide", "min_jerk", "model", "phase_encoding", "predictive", "residual_window"]


def min_jerk(phase: torch.Tensor) -> torch.Tensor:
    """Minimum-jerk profile s(t) = 10t³ − 15t⁴ + 6t⁵ (s(0) = 0, s(1) = 1, zero end velocity/acceleration).

    Args:
        phase: (...,) phase in [0, 1].

    Returns:
        (...,) s(t), same shape and dtype.
    """
    return phase**3 * (10.0 - 15.0 * phase + 6.0 * phase**2)


def residual_window(phase: torch.Tensor, power: float) -> torch.Tensor:
    """Window w(t) = 1 − |1 − 2t|^p: 0 at t = 0 and t = 1, flat near 1 in the middle.

    It is linear in t near both ends, so the residual (which also vanishes linearly there)
    divided by it stays bounded.

    Args:
        phase: (...,) phase in [0, 1].
        power: p >= 1.

    Returns:
        (...,) w(t).
    """
    return 1.0 - torch.abs(1.0 - 2.0 * phase) ** power


def phase_encoding(phase: torch.Tensor, num_frequencies: int) -> torch.Tensor:
    """Fourier features of the phase: [t, sin 2πkt, cos 2πkt for k = 1..K].

    Args:
        phase: (...,) phase in [0, 1].
        num_frequencies: K >= 0.

    Returns:
        (..., 1 + 2K) features.
    """
    t = phase.unsqueeze(-1)
    if num_frequencies == 0:
        return t
    k = torch.arange(1, num_frequencies + 1, dtype=phase.dtype) * (2 * math.pi)
    return torch.cat([t, torch.sin(t * k), torch.cos(t * k)], dim=-1)


class BatchedLinear(nn.Module):
    """``M`` independent affine maps applied at once: (M, S, in) -> (M, S, out)."""

    def __init__(self, num_models: int, in_features: int, out_features: int, *, generator: torch.Generator) -> None:
        super().__init__()
        bound = 1.0 / math.sqrt(in_features)  # torch.nn.Linear's default init
        w = (torch.rand(num_models, in_features, out_features, generator=generator) * 2 - 1) * bound
        b = (torch.rand(num_models, 1, out_features, generator=generator) * 2 - 1) * bound
        self.weight = nn.Parameter(w)
        self.bias = nn.Parameter(b)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Apply model m's map to x[m].

        Args:
            x: (M, ..., in).

        Returns:
            (M, ..., out).
        """
        shape = x.shape
        out = torch.baddbmm(self.bias, x.reshape(shape[0], -1, shape[-1]), self.weight)
        return out.reshape(*shape[:-1], out.shape[-1])


def _mlp(num_models: int, sizes: Sequence[int], generator: torch.Generator) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(BatchedLinear(num_models, sizes[i], sizes[i + 1], generator=generator))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class CNMP(nn.Module):
    """``M`` conditional neural movement primitives over J joints, evaluated in one batch.

    Args:
        num_models: M, the number of independent networks (types, or types × folds).
        num_joints: J.
        encoder_widths: hidden widths of the encoder h.
        decoder_widths: hidden widths of the query network g.
        latent_size: size of r.
        phase_features: K, Fourier frequencies of the phase input (0: the scalar phase only).
        generator: torch generator for the weight initialisation (the seed lives there).
    """

    def __init__(
        self,
        num_models: int,
        num_joints: int,
        encoder_widths: Sequence[int],
        decoder_widths: Sequence[int],
        latent_size: int,
        *,
        phase_features: int = 0,
        generator: torch.Generator,
    ) -> None:
        super().__init__()
        self.num_models = int(num_models)
        self.num_joints = int(num_joints)
        self.phase_features = int(phase_features)
        d_x = 1 + 2 * self.phase_features
        self.encoder = _mlp(num_models, [d_x + num_joints, *encoder_widths, latent_size], generator)
        self.decoder = _mlp(num_models, [latent_size + d_x, *decoder_widths, 2 * num_joints], generator)

    def encode(self, obs: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """The representation r: the masked mean of the encoded observations.

        Args:
            obs: (M, B, N, 1 + J) observations (phase, scaled Δθ).
            mask: (M, B, N) 1 for a used observation slot, 0 for padding.

        Returns:
            (M, B, latent) r.
        """
        x = phase_encoding(obs[..., 0], self.phase_features)
        h = self.encoder(torch.cat([x, obs[..., 1:]], dim=-1))
        m = mask.unsqueeze(-1)
        return (h * m).sum(-2) / m.sum(-2).clamp_min(1.0)

    def query_features(self, phase: torch.Tensor, *, encoded: bool = False) -> torch.Tensor:
        """The phase part of the decoder's first layer, W_q·φ(t), without its bias.

        The first layer acts on [r, φ(t)], so it splits into W_r·r (once per conditioning
        set, in :meth:`decode`) plus W_q·φ(t) (once per query phase).

        Args:
            phase: (M, ...) phases with a leading model axis, or with ``encoded`` their
                features (M, ..., 1 + 2K) from :func:`phase_encoding`.
            encoded: ``phase`` already holds the Fourier features.

        Returns:
            (M, ..., H) with H the first decoder width.
        """
        first = self.decoder[0]
        w_q = first.weight[:, -(1 + 2 * self.phase_features) :]
        q = phase if encoded else phase_encoding(phase, self.phase_features)
        shape = q.shape
        out = torch.bmm(q.reshape(shape[0], -1, shape[-1]), w_q)
        return out.reshape(*shape[:-1], out.shape[-1])

    def decode(self, r: torch.Tensor, query_h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The query network g from r and the phase part of its first layer.

        Args:
            r: (M, B, latent) representations.
            query_h: (M, B, Q, H) :meth:`query_features` of the query phases.

        Returns:
            mu_net and sigma_net = softplus(raw), each (M, B, Q, J).
        """
        first = self.decoder[0]
        w_r = first.weight[:, : r.shape[-1]]
        h_r = torch.baddbmm(first.bias, r, w_r)  # (M, B, H)
        h = query_h + h_r.unsqueeze(-2)
        for layer in list(self.decoder)[1:]:
            h = layer(h)
        mu, raw = h.split(self.num_joints, dim=-1)
        return mu, F.softplus(raw)

    def forward(
        self, obs: torch.Tensor, mask: torch.Tensor, query: torch.Tensor, *, grid: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Predict the raw residual distribution at the query phases.

        Args:
            obs: (M, B, N, 1 + J) observations (phase, scaled Δθ).
            mask: (M, B, N) 1 for a used observation slot, 0 for padding.
            query: (M, B, Q) query phases; or, with ``grid``, (M, B, Q) integer indices into it.
            grid: optional (P,) phase grid the query indexes (training queries lie on it);
                then the first decoder layer is split (:meth:`query_features`, :meth:`decode`),
                the same function up to float rounding, about 3× fewer first-layer operations.

        Returns:
            mu_net (M, B, Q, J) and sigma_net = softplus(raw) (M, B, Q, J), in scaled units,
            before the window and the floor are applied.
        """
        r = self.encode(obs, mask)
        if grid is None:
            # One affine map of [r, φ(t)], as the weights are stored: a conditioning set's
            # prediction does not depend on what else is in the batch, up to float32 rounding
            # (torch picks its kernels by batch shape, so the last bits may differ).
            q = phase_encoding(query, self.phase_features)
            r = r.unsqueeze(-2).expand(*q.shape[:-1], r.shape[-1])
            out = self.decoder(torch.cat([r, q], dim=-1))
            mu, raw = out.split(self.num_joints, dim=-1)
            return mu, F.softplus(raw)
        # φ of the grid is a constant table: index it, then only the phase part of the first
        # layer (1 + 2K inputs, not latent + 1 + 2K) runs per target.
        features = phase_encoding(grid, self.phase_features)[query]  # (M, B, Q, 1 + 2K)
        return self.decode(r, self.query_features(features, encoded=True))


def predictive(
    net: CNMP,
    obs: torch.Tensor,
    mask: torch.Tensor,
    query: torch.Tensor,
    *,
    sigma_floor: float,
    window_power: float,
    grid: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Windowed residual mean and σ in scaled units (see the module docstring).

    Args:
        net: the CNMP.
        obs, mask, query, grid: as :meth:`CNMP.forward`.
        sigma_floor: σ floor in scaled units.
        window_power: p of :func:`residual_window`.

    Returns:
        mean (M, B, Q, J) = w·μ_net and std (M, B, Q, J) = w·σ_net + floor, scaled units.
    """
    mu, sig = net(obs, mask, query, grid=grid)
    w = residual_window(query if grid is None else grid[query], window_power).unsqueeze(-1)
    return w * mu, w * sig + sigma_floor


def model(
    net: CNMP,
    obs: torch.Tensor,
    mask: torch.Tensor,
    query: torch.Tensor,
    target: torch.Tensor | None = None,
    *,
    sigma_floor: float,
    window_power: float,
    name: str = "cnmp",
    grid: torch.Tensor | None = None,
) -> torch.Tensor:
    """Pyro model: the scaled residual targets are Normal around the windowed CNMP prediction.

    Args:
        net: the CNMP (registered with ``pyro.module("cnmp", net)``).
        obs, mask, query, grid: as :meth:`CNMP.forward`.
        target: (M, B, Q, J) observed scaled residuals, or None to sample.
        sigma_floor: σ floor in scaled units.
        window_power: p of :func:`residual_window`.
        name: name under which the network's parameters enter Pyro's param store.

    Returns:
        The (observed or sampled) targets, (M, B, Q, J).
    """
    pyro.module(name, net)
    mean, std = predictive(net, obs, mask, query, sigma_floor=sigma_floor, window_power=window_power, grid=grid)
    m, b, q, _ = mean.shape
    with pyro.plate("models", m, dim=-3), pyro.plate("batch", b, dim=-2), pyro.plate("targets", q, dim=-1):
        return pyro.sample("y", dist.Normal(mean, std).to_event(1), obs=target)


def guide(
    net: CNMP,
    obs: torch.Tensor,
    mask: torch.Tensor,
    query: torch.Tensor,
    target: torch.Tensor | None = None,
    *,
    sigma_floor: float,
    window_power: float,
    name: str = "cnmp",
    grid: torch.Tensor | None = None,
) -> None:
    """Empty guide: with no latent sites, SVI on :func:`model` is maximum likelihood."""
    del net, obs, mask, query, target, sigma_floor, window_power, name, grid
