"""Lever of issue 18 measured: a two-level HSMM whose states emit sub-HMMs (experimental, not a library feature).

The model (M. J. Johnson and A. Willsky 2013, "Bayesian nonparametric hidden semi-Markov models",
JMLR 14, section 5, and ``pyhsmm_subhmms``): the sticky HDP-HSMM of :mod:`bayeskino.hsmm` at the top
level, unchanged (weak-limit β and rows, explicit durations, concentrations), but a segment of state
k is emitted by a small HMM of its own instead of i.i.d. frames: S sub-states with Gaussian
emissions ``N(mu_ks, Sigma_ks)`` (the NIW prior of the Gaussian emissions), an initial distribution
``pi_k ~ Dir(1)`` and transition rows ``A_k[s] ~ Dir(1)``. A phase made of several movements in
order (a drawn shape, a wiping stroke and its return, a shake's two half-oscillations) is then one
state, and the per-frame mixture-weight cost of a mixture emission is not paid. The coarsened
likelihood enters as in the library: every frame's Gaussian log density times ζ (the frame-level
rule's ζ, :mod:`bayeskino.hsmm.coarsening`); the sub-state paths, like the segmentation, are not
tempered.

The sampler is :class:`bayeskino.hsmm.gibbs.HSMMGibbs` with three pieces replaced: the segmentation
is drawn by FFBS on the (N, T, D, L) tensor of whole-segment sub-HMM log-likelihoods (a forward
pass of every state's sub-HMM from every start, O(N T D L S^2); :func:`bayeskino.hsmm.segmental.
segment_sample`), the sub-states given the segmentation by FFBS within the segments, and the
emission update is the NIW draw of the L × S sub-states from their ζ-weighted statistics plus the
Dirichlet draws of the sub-HMMs; the demonstration offsets (on by default, as in the library) are
drawn from their Gaussian conditional given the L × S sub-state means. No split-merge moves (they
score states by i.i.d. Gaussian evidence, which this model does not have): the control row is the
library default with the moves off.

Usage::

    python benchmarks/bench_subhmm.py --data lasa --data bartender:0:place --sub 3
    python benchmarks/bench_subhmm.py --data fender --control      # the library default without the moves
    python benchmarks/bench_subhmm.py --data lasa --set demo_offsets=False

Prints one row per data set: accuracy (one-to-one), used states, ζ, R-hat of the log-likelihood,
wall time. Data sets as ``bench_segmentation.py``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from bayeskino.hsmm import gibbs as gibbs_mod
from bayeskino.hsmm import offsets
from bayeskino.hsmm._random import log_dirichlet
from bayeskino.hsmm.durations import duration_tables
from bayeskino.hsmm.emissions.gaussian import GaussianEmission, emission_log_likelihoods
from bayeskino.hsmm.messages import _lse, _sample_choice
from bayeskino.hsmm.segmental import segment_sample

Array = jax.Array
SUB = 3  # sub-states per state (--sub)


def sub_segment_log_likelihoods(frame_ll: Array, log_pi0: Array, log_a: Array, d_max: int) -> Array:
    """(N, T, D, L) log p(x[s : s + d] | state k) of every state's sub-HMM, from (N, T, L, S) frame densities."""
    n, t, num, s = frame_ll.shape
    pad = jnp.concatenate([frame_ll, jnp.zeros((n, d_max, num, s), frame_ll.dtype)], axis=1)
    alpha0 = log_pi0[None, None] + frame_ll

    def step(alpha: Array, d: Array) -> tuple[Array, Array]:
        nxt = lax.dynamic_slice_in_dim(pad, d, t, axis=1)
        alpha = _lse(alpha[..., :, None] + log_a[None, None], -2) + nxt
        return alpha, _lse(alpha, -1)

    _, rest = lax.scan(step, alpha0, jnp.arange(1, d_max))
    out = jnp.concatenate([_lse(alpha0, -1)[None], rest], axis=0)  # (D, N, T, L)
    return jnp.transpose(out, (1, 2, 0, 3))


def sample_substates(key: Array, frame_ll: Array, log_pi0: Array, log_a: Array, labels: Array, lengths: Array) -> Array:
    """(N, T) sub-states drawn given the segmentation (labels), FFBS within every segment."""

    def one(k: Array, ll: Array, lab: Array, n: Array) -> Array:
        t_max = lab.shape[0]
        pos = jnp.arange(t_max)
        prev = jnp.concatenate([jnp.full((1,), -1, lab.dtype), lab[:-1]])
        start = (pos == 0) | (lab != prev)
        ll_k = ll[pos, lab]  # (T, S)
        a_t = log_a[lab]  # (T, S, S)
        pi_t = log_pi0[lab]

        def fwd(carry: Array, inp: tuple) -> tuple[Array, Array]:
            ll_i, a_i, pi_i, st_i = inp
            a = ll_i + jnp.where(st_i, pi_i, _lse(carry[:, None] + a_i, 0))
            return a, a

        _, alpha = lax.scan(fwd, jnp.zeros((ll.shape[-1],), ll.dtype), (ll_k, a_t, pi_t, start))
        nxt_start = jnp.concatenate([start[1:], jnp.ones((1,), bool)])
        end = nxt_start | (pos == n - 1)
        us = jax.random.uniform(k, (t_max,))

        def bwd(nxt: Array, inp: tuple) -> tuple[Array, Array]:
            a_i, end_i, a_next, u = inp
            w = a_i + jnp.where(end_i, 0.0, a_next[:, nxt])
            s = _sample_choice(u, w).astype(jnp.int32)
            return s, s

        a_next = jnp.concatenate([a_t[1:], a_t[-1:]], axis=0)
        _, sub = lax.scan(bwd, jnp.asarray(0, jnp.int32), (alpha, end, a_next, us), reverse=True)
        return jnp.where(pos < n, sub, 0)

    keys = jax.random.split(key, labels.shape[0])
    return jax.vmap(one)(keys, frame_ll, labels, lengths)


def positional_substates(labels: Array, lengths: Array, s: int) -> Array:
    """(N, T) sub-states that cut every segment into S consecutive equal parts (the first sweep's)."""

    def one(lab: Array, n: Array) -> Array:
        t_max = lab.shape[0]
        pos = jnp.arange(t_max)
        prev = jnp.concatenate([jnp.full((1,), -1, lab.dtype), lab[:-1]])
        start = (pos == 0) | (lab != prev)
        first = lax.cummax(jnp.where(start, pos, 0))
        nxt_start = jnp.concatenate([start[1:], jnp.ones((1,), bool)]) | (pos == n - 1)
        last = lax.cummin(jnp.where(nxt_start, pos, t_max), reverse=True)
        frac = (pos - first) / jnp.maximum(last - first + 1, 1)
        return jnp.minimum((frac * s).astype(jnp.int32), s - 1)

    return jax.vmap(one)(labels, lengths)


class SubHMMGibbs(gibbs_mod.HSMMGibbs):
    """The library's kernel with sub-HMM emissions: params.mean (L, S, F), cov (L, S, F, F), ar (L, S, S + 1)."""

    def _centred(self, offset: Array | None) -> Array:
        return self.emission.centred(offset)

    def _frame_ll(self, params: gibbs_mod.GibbsParams) -> Array:
        num, s, f = params.mean.shape
        x = self._centred(params.offset)
        ll = emission_log_likelihoods(x, params.mean.reshape(num * s, f), params.cov.reshape(num * s, f, f))
        return self.zeta * ll.reshape(*ll.shape[:2], num, s)

    @staticmethod
    def _sub_tables(params: gibbs_mod.GibbsParams) -> tuple[Array, Array]:
        s = params.mean.shape[1]
        return params.ar[..., s], params.ar[..., :s]  # log_pi0 (L, S), log_A (L, S, S)

    def _sample_sub_emissions(
        self, key: Array, labels: Array, sub: Array, offset: Array | None = None
    ) -> tuple[Array, Array, Array]:
        num, s, f, dt = self.config.max_states, SUB, self.num_features, self.dtype
        k_niw, k_a, k_pi = jax.random.split(key, 3)
        virt = jax.nn.one_hot(labels * s + sub, num * s, dtype=dt) * (self.zeta * self.mask)[..., None]
        x = self._centred(offset)
        count = jnp.sum(virt, axis=(0, 1))
        sx = jnp.einsum("ntl,ntf->lf", virt, x)
        sxx = jnp.einsum("ntl,ntf,ntg->lfg", virt, x, x)
        mean, cov = GaussianEmission.sample_niw(self.emission, k_niw, count, sx, sxx)
        pos = jnp.arange(labels.shape[1])[None]
        valid = pos < self.lengths[:, None]
        same_next = valid[:, :-1] & valid[:, 1:] & (labels[:, 1:] == labels[:, :-1])
        prev = jnp.concatenate([jnp.full_like(labels[:, :1], -1), labels[:, :-1]], axis=1)
        starts = valid & (labels != prev)
        oh_k = jax.nn.one_hot(labels, num, dtype=dt)
        oh_s = jax.nn.one_hot(sub, s, dtype=dt)
        trans = jnp.einsum("ntk,nts,ntr->ksr", oh_k[:, :-1] * same_next[..., None], oh_s[:, :-1], oh_s[:, 1:])
        init = jnp.einsum("ntk,nts->ks", oh_k * starts[..., None], oh_s)
        log_a = log_dirichlet(k_a, 1.0 + trans)
        log_pi0 = log_dirichlet(k_pi, 1.0 + init)
        ar = jnp.concatenate([log_a, log_pi0[..., None]], axis=-1)
        return mean.reshape(num, s, f), cov.reshape(num, s, f, f), ar

    def _prior_params(self, key: Array, hyper: Array | None = None, *, emissions: bool = True):
        base = super()._prior_params(key, hyper, emissions=False)
        num, s, f, dt = self.config.max_states, SUB, self.num_features, self.dtype
        n, t, _ = self.x.shape
        zeros = jnp.zeros((n, t), jnp.int32)
        mean, cov, ar = self._sample_sub_emissions(jax.random.fold_in(key, 11), zeros, zeros)
        if not emissions:
            mean, cov = jnp.zeros((num, s, f), dt), jnp.broadcast_to(jnp.eye(f, dtype=dt), (num, s, f, f))
        return base._replace(mean=mean, cov=cov, ar=ar)

    def _summary(self, params: gibbs_mod.GibbsParams) -> tuple[Array, Array, Array]:
        mean = jnp.mean(params.mean, axis=1)
        cov = jnp.mean(params.cov, axis=1)
        return mean, cov, jnp.zeros((*mean.shape, 0), self.dtype)

    def _empty_draw(self, params: gibbs_mod.GibbsParams) -> gibbs_mod.GibbsDraw:
        mean, cov, ar = self._summary(params)
        return super()._empty_draw(params._replace(mean=mean, cov=cov, ar=ar))

    def _sweep_impl(self, state, given=None, use_given=False):
        cfg = self.config
        params = state.params
        key, k_ffbs, k_upd, k_sub = jax.random.split(state.rng_key, 4)
        log_tr = gibbs_mod._hsmm_transition(params.log_rows)
        tables = duration_tables(self.family, params.duration, cfg.max_duration)
        frame_ll = self._frame_ll(params)
        log_pi0, log_a = self._sub_tables(params)
        seg_ll = sub_segment_log_likelihoods(frame_ll, log_pi0, log_a, cfg.max_duration)

        def ffbs(_: None):
            return segment_sample(
                k_ffbs, params.log_initial, log_tr, tables[0], tables[1], seg_ll, self.lengths, censored=cfg.censored
            )

        shapes = jax.eval_shape(ffbs, None)

        def from_given(_: None):
            smp = jax.vmap(gibbs_mod._segments_from_states)(given, self.lengths)
            return jax.tree.map(lambda a, s: a.astype(s.dtype), smp, shapes[0]), jnp.zeros(
                shapes[1].shape, shapes[1].dtype
            )

        smp, loglik = ffbs(None) if given is None else lax.cond(use_given, from_given, ffbs, None)
        labels = jnp.maximum(smp.states, 0)
        first = jnp.asarray(use_given) if given is not None else jnp.asarray(False)
        sub = lax.cond(
            first,
            lambda _: positional_substates(labels, self.lengths, SUB),
            lambda _: sample_substates(k_sub, frame_ll, log_pi0, log_a, labels, self.lengths),
            None,
        )
        # log p_zeta(x, z | theta): segments' sub-HMM likelihoods, durations, transitions, initial states
        t_max = labels.shape[1]
        pos = jnp.arange(t_max)[None, :]
        valid = pos < smp.num_segments[:, None]
        last = pos == smp.num_segments[:, None] - 1
        st = jnp.maximum(smp.seg_state, 0)
        dlen = jnp.clip(smp.seg_length - 1, 0, cfg.max_duration - 1)
        n_idx = jnp.arange(labels.shape[0])[:, None]
        lp_seg = jnp.sum(jnp.where(valid, seg_ll[n_idx, jnp.minimum(smp.seg_start, t_max - 1), dlen, st], 0.0))
        dur_tab = tables[0][st, dlen]
        if cfg.censored:
            dur_tab = jnp.where(last, tables[1][st, dlen], dur_tab)
        nxt = jnp.concatenate([st[:, 1:], st[:, :1]], axis=1)
        log_joint = (
            lp_seg
            + jnp.sum(jnp.where(valid, dur_tab, 0.0))
            + jnp.sum(jnp.where(valid & ~last, log_tr[st, nxt], 0.0))
            + jnp.sum(params.log_initial[st[:, 0]])
        )
        mean_s, cov_s, ar_s = self._summary(params)
        draw = gibbs_mod.GibbsDraw(
            jnp.exp(params.log_beta),
            jnp.exp(log_tr),
            jnp.exp(params.log_initial),
            params.duration,
            mean_s,
            cov_s,
            smp.states.astype(self.label_dtype),
            loglik,
            log_joint,
            smp.num_segments,
            ar_s,
            params.hyper,
            params.offset,
        )
        k_em, k_rest = jax.random.split(k_upd)
        mean, cov, ar = self._sample_sub_emissions(k_em, labels, sub, params.offset)
        zero = self.emission.zero_stats()
        rest = self._update_params_no_emission(k_rest, params, labels, smp, zero)
        offset = params.offset
        if self.offsets:  # the offsets' Gaussian conditional given the L x S sub-state means
            num, s, f = mean.shape
            offset = offsets.sample_offsets(
                jax.random.fold_in(k_em, 7), self.x, self.zeta * self.mask, labels * s + sub,
                mean.reshape(num * s, f), cov.reshape(num * s, f, f), cfg.offset_scale,
            )  # fmt: skip
        new_params = rest._replace(mean=mean, cov=cov, ar=ar, offset=offset)
        return state._replace(params=new_params, draw=draw, rng_key=key)

    def _update_params_no_emission(self, key, params, labels, smp, zero):
        """The library's update of everything but the emissions (their draw is discarded)."""
        placeholder = params._replace(mean=params.mean[:, 0], cov=params.cov[:, 0], ar=params.ar[:, :, :0])
        if self.offsets:  # the library's update would draw offsets given the placeholder means
            saved, self.offsets = self.offsets, False
            try:
                return super()._update_params(key, placeholder, labels, smp, zero)
            finally:
                self.offsets = saved
        return super()._update_params(key, placeholder, labels, smp, zero)


def main() -> None:
    global SUB
    import bench_segmentation as bs

    from bayeskino import hsmm
    from bayeskino.containers.hsmm import HSMMConfig

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", action="append", required=True)
    ap.add_argument("--sub", type=int, default=3)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--control", action="store_true", help="the library's frame model (moves off)")
    ap.add_argument("--key", type=int, default=0)
    args = ap.parse_args()
    SUB = args.sub
    over = bs.parse_overrides(args.set)
    cfg = dataclasses.replace(HSMMConfig(num_chains=2, num_warmup=100, num_samples=100), **over)
    if not args.control:
        gibbs_mod.HSMMGibbs = SubHMMGibbs  # fit_arrays imports the kernel class from the module at call time
    print(f"{'control (frame model)' if args.control else f'sub-HMM S={SUB}'}; overrides {over}")
    print("| data | accuracy | states | ζ | R-hat ll | fit s |")
    print("|---|---|---|---|---|---|")
    for name in bs.expand(args.data):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            post, truth = bs.fit_one(name, cfg, key=args.key, split_merge=False)
        s = hsmm.segmentation_scores(list(post.reference_states), truth)
        d = post.diagnostics
        print(
            f"| {name} | {s.accuracy:.3f} | {s.num_states} | {float(post.config.coarsening):.3f} | "
            f"{d.get('rhat_log_likelihood', np.nan):.2f} | {time.perf_counter() - t0:.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
