"""The weak-limit sticky HDP-HSMM as a NumPyro model (marginal likelihood by the forward filter).

``hsmm_model(x, lengths, config)`` with data: the state sequences are summed out by
:func:`~bayeskino.hsmm.messages.hsmm_log_likelihood` inside ``numpyro.factor``, so NUTS samples
the continuous parameters (``run_nuts``). With ``x=None`` it also simulates state sequences and
observations (``numpyro.infer.Predictive`` gives prior predictive draws).

Sites: ``beta (L,)``, ``rows (L, L)`` (full rows; the HSMM removes the diagonal), ``initial (L,)``,
``rate (L,)`` (Poisson) -- geometric durations use the rows' diagonal --, ``mean (L, F)`` and
``cov (L, F, F)`` (full) or ``var (L, F)`` (diag). With ``config.ar_order = p > 0`` (autoregressive
emissions, see :mod:`.emissions.ar`) ``mean`` is replaced by ``ar_z (L, F, P)``, standard normal, and the
deterministic ``ar = M0 + Sigma^{1/2} ar_z / sqrt(lambda)`` (``A | Sigma ~ MN(M0, Sigma, I / lambda)``);
``cov`` / ``var`` are then the innovation covariances. Simulated AR sequences start from p frames
drawn from N(0, I) (standardised units; the fitted model conditions on them).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
from jax import lax

from bayeskino.containers.hsmm import HSMMConfig
from bayeskino.errors import ConfigError
from bayeskino.hsmm.boundaries import frame_rank_gaps, weights_from_gaps
from bayeskino.hsmm.durations import duration_family, duration_tables
from bayeskino.hsmm.emissions.ar import ar_emission_log_likelihoods, ar_prior_mean, lagged_regressors
from bayeskino.hsmm.emissions.gaussian import emission_log_likelihoods
from bayeskino.hsmm.messages import hsmm_log_likelihood, hsmm_sample

__all__ = ["hsmm_model", "model_parameters", "run_nuts"]

Array = jax.Array


def model_parameters(config: HSMMConfig, num_features: int) -> dict[str, Array]:
    """Sample the HDP-HSMM parameters (inside a numpyro model); returns the derived arrays.

    Returns:
        dict with ``log_initial (L,)``, ``log_transition (L, L)`` (zero diagonal), ``duration (L, P)``,
        ``mean (L, F)``, ``cov (L, F, F)``, ``beta (L,)``; AR emissions add ``ar (L, F, pF + 1)``
        (``mean`` is then zero and unused).
    """
    num, f = config.max_states, num_features
    if config.duration == "negbin":
        raise ConfigError("NUTS cannot sample the NB shape r (discrete); use sampler='gibbs' or another family.")
    if config.ar_order > 0 and config.ar_structure != "full":
        raise ConfigError(
            f"the NumPyro model has the full AR only; ar_structure={config.ar_structure!r} needs sampler='gibbs'."
        )
    if config.kappa > 0 and (config.alpha_prior is not None or config.kappa_prior is not None):
        raise ConfigError(
            "the NumPyro model resamples alpha and gamma of the HSMM only; a sticky HMM (kappa > 0) with "
            "alpha_prior or kappa_prior needs sampler='gibbs' (or set alpha_prior=None, kappa_prior=None)."
        )
    alpha = config.alpha if config.alpha_prior is None else numpyro.sample("alpha", dist.Gamma(*config.alpha_prior))
    gamma = config.gamma if config.gamma_prior is None else numpyro.sample("gamma", dist.Gamma(*config.gamma_prior))
    beta = numpyro.sample("beta", dist.Dirichlet(jnp.ones((num,)) * gamma / num))
    conc = alpha * beta[None, :] + config.kappa * jnp.eye(num)
    rows = numpyro.sample("rows", dist.Dirichlet(conc).to_event(1))
    initial = numpyro.sample("initial", dist.Dirichlet(jnp.full((num,), config.init_concentration / num)))
    if config.duration == "poisson":
        rate = numpyro.sample("rate", dist.Gamma(config.duration_shape, config.duration_rate).expand([num]).to_event(1))
        duration = rate[:, None]
    else:
        duration = jnp.clip(jnp.diagonal(rows), 1e-12, 1.0 - 1e-7)[:, None]
    nu0 = f + config.niw_nu0_extra
    if config.ar_order > 0:
        ar, cov = _ar_parameters(config, num, f, nu0)
        mean = jnp.zeros((num, f))
    elif config.emission == "full":
        psi = config.niw_scale * max(nu0 - f - 1.0, 1.0) * jnp.eye(f)
        cov = numpyro.sample("cov", dist.InverseWishart(nu0, psi).expand([num]).to_event(1))
        chol = jnp.linalg.cholesky(cov)
        mean = numpyro.sample(
            "mean", dist.MultivariateNormal(jnp.zeros(f), scale_tril=chol / math.sqrt(config.niw_kappa0)).to_event(1)
        )
    else:
        psi = config.niw_scale * max(nu0 - 2.0, 1e-3)
        var = numpyro.sample("var", dist.InverseGamma(0.5 * nu0, 0.5 * psi).expand([num, f]).to_event(2))
        mean = numpyro.sample("mean", dist.Normal(0.0, jnp.sqrt(var / config.niw_kappa0)).to_event(2))
        cov = var[:, :, None] * jnp.eye(f)[None]
    eye = jnp.eye(num, dtype=bool)
    off = jnp.where(eye, -jnp.inf, jnp.log(rows))
    log_tr = off - jax.nn.logsumexp(off, axis=1, keepdims=True)
    out = {
        "log_initial": jnp.log(initial),
        "log_transition": log_tr,
        "duration": duration,
        "mean": mean,
        "cov": cov,
        "beta": beta,
        "hyper": jnp.stack([jnp.asarray(v, beta.dtype) for v in (alpha, gamma, config.kappa)]),
    }
    if config.ar_order > 0:
        out["ar"] = ar
    return out


def _ar_parameters(config: HSMMConfig, num: int, f: int, nu0: float) -> tuple[Array, Array]:
    """MNIW prior of the AR emissions (sites ``cov``/``var`` and ``ar_z``): ``(ar (L, F, P), cov (L, F, F))``."""
    p = config.ar_order * f + 1
    if config.emission == "full":
        psi = config.ar_noise_scale * max(nu0 - f - 1.0, 1.0) * jnp.eye(f)
        cov = numpyro.sample("cov", dist.InverseWishart(nu0, psi).expand([num]).to_event(1))
        root = jnp.linalg.cholesky(cov)
    else:
        psi = config.ar_noise_scale * max(nu0 - 2.0, 1e-3)
        var = numpyro.sample("var", dist.InverseGamma(0.5 * nu0, 0.5 * psi).expand([num, f]).to_event(2))
        cov = var[:, :, None] * jnp.eye(f)[None]
        root = jnp.sqrt(var)[:, :, None] * jnp.eye(f)[None]
    z = numpyro.sample("ar_z", dist.Normal(0.0, 1.0).expand([num, f, p]).to_event(3))
    ar = ar_prior_mean(f, config.ar_order, z.dtype)[None] + root @ z / math.sqrt(config.ar_prior_precision)
    return numpyro.deterministic("ar", ar), cov


def _emission_ll(x: Array, p: dict[str, Array], config: HSMMConfig) -> Array:
    """(N, T, L) emission log densities under sampled parameters (Gaussian or AR)."""
    if config.ar_order > 0:
        reg = lagged_regressors(x, config.ar_order)
        return ar_emission_log_likelihoods(x, reg, p["ar"], p["cov"], config.ar_order)
    return emission_log_likelihoods(x, p["mean"], p["cov"])


def hsmm_model(
    x: Array | None,
    lengths: Array,
    config: HSMMConfig,
    num_features: int,
    rank_gaps: Array | None = None,
) -> None:
    """The HDP-HSMM: parameters, then the marginal likelihood of ``x`` or simulated data.

    Args:
        x: (N, T, F) padded standardised observations, or None to simulate.
        lengths: (N,) valid samples per sequence (with ``x=None``: lengths to simulate; T = max).
        config: model settings (static).
        num_features: F.
        rank_gaps: (N, T) ``log(1 - u)`` of the frames' speed ranks for the boundary prior
            (:func:`bayeskino.hsmm.boundaries.frame_rank_gaps`; site ``boundary`` ~ Gamma when the
            config gives ``boundary_hyperprior``), or None.
    """
    p = model_parameters(config, num_features)
    tables = duration_tables(duration_family(config.duration), p["duration"], config.max_duration)
    if x is not None:
        if config.coarsening == "auto":
            raise ConfigError(
                "hsmm_model needs a numeric HSMMConfig.coarsening; resolve 'auto' with "
                "bayeskino.hsmm.coarsening.resolve_coarsening(config, sequences) first (fit_arrays and run_nuts do)."
            )
        ll = float(config.coarsening) * _emission_ll(x, p, config)  # the coarsened likelihood (1: the ordinary one)
        log_boundary = None
        if rank_gaps is not None:
            log_boundary = weights_from_gaps(rank_gaps, _boundary_concentration(config, x.dtype))
        total = hsmm_log_likelihood(
            p["log_initial"],
            p["log_transition"],
            tables[0],
            tables[1],
            ll,
            length=lengths,
            censored=config.censored,
            log_boundary=log_boundary,
        )
        numpyro.factor("hsmm", jnp.sum(total))
        return
    t_max = int(np.max(np.asarray(lengths)))
    key = numpyro.prng_key()
    states, obs = _simulate(key, p, tables[0], len(np.asarray(lengths)), t_max, config.ar_order)
    mask = jnp.arange(t_max)[None, :] < jnp.asarray(lengths)[:, None]
    numpyro.deterministic("states", jnp.where(mask, states, -1))
    numpyro.deterministic("x", jnp.where(mask[..., None], obs, 0.0))


def _simulate(
    key: Array, p: dict[str, Array], log_pmf: Array, n: int, t_max: int, order: int = 0
) -> tuple[Array, Array]:
    """Simulate (N, T) states and (N, T, F) observations step by step (remaining-duration counter).

    ``order > 0``: AR observations, the first ``order`` frames from N(0, I).
    """
    f = p["mean"].shape[1]
    chol = jnp.linalg.cholesky(p["cov"])

    def one(k: Array) -> tuple[Array, Array]:
        k0, k1, k2 = jax.random.split(k, 3)
        s0 = jax.random.categorical(k0, p["log_initial"])
        d0 = jax.random.categorical(k1, log_pmf[s0]) + 1

        def step(carry: tuple, kt: Array) -> tuple:
            s, left = carry
            ka, kb = jax.random.split(kt)
            new_s = jax.random.categorical(ka, p["log_transition"][s])
            new_d = jax.random.categorical(kb, log_pmf[new_s]) + 1
            switch = left == 0
            s = jnp.where(switch, new_s, s)
            left = jnp.where(switch, new_d, left)
            return (s, left - 1), s

        (_, _), states = lax.scan(step, (s0, d0), jax.random.split(k2, t_max))
        return states, jnp.zeros((t_max, f))

    keys = jax.random.split(key, n + 1)
    states, _ = jax.vmap(one)(keys[:n])
    z = jax.random.normal(keys[n], (n, t_max, f))
    noise = jnp.einsum("ntfg,ntg->ntf", chol[states], z)
    if order == 0:
        return states, p["mean"][states] + noise

    def ar_step(hist: Array, inp: tuple) -> tuple:  # hist (N, order, F), newest first
        s, e, zt, t = inp
        xr = jnp.concatenate([hist.reshape(n, -1), jnp.ones((n, 1))], axis=1)
        y = jnp.where(t < order, zt, jnp.einsum("nfp,np->nf", p["ar"][s], xr) + e)
        return jnp.concatenate([y[:, None], hist[:, :-1]], axis=1), y

    inputs = (states.T, jnp.swapaxes(noise, 0, 1), jnp.swapaxes(z, 0, 1), jnp.arange(t_max))
    _, obs = lax.scan(ar_step, jnp.zeros((n, order, f)), inputs)
    return states, jnp.swapaxes(obs, 0, 1)


def _boundary_concentration(config: HSMMConfig, dtype: jnp.dtype) -> Array:
    """The boundary prior's ``b``: a Gamma site under ``config.boundary_hyperprior``, else the config's value."""
    if config.boundary_hyperprior is None:
        return jnp.asarray(config.boundary_concentration, dtype)
    shape, rate = config.boundary_hyperprior
    return numpyro.sample("boundary", dist.Gamma(shape, rate))


def run_nuts(
    xpad: np.ndarray,
    lengths: np.ndarray,
    config: HSMMConfig,
    *,
    key: Array,
    num_samples: int,
    progress_bar: bool = False,
    speed: list[np.ndarray] | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """NUTS on the marginal likelihood, initialised from a short Gibbs run (small data only).

    ``speed``: per sequence, the speeds of the boundary prior (see :func:`~bayeskino.hsmm.fit_arrays`).

    Returns:
        ``(draws, {})`` with the same fields as the Gibbs draws (state sequences drawn by FFBS
        given each NUTS draw; ``log_joint`` = the model's log density).
    """
    from numpyro.infer import MCMC, NUTS, init_to_value

    from bayeskino.hsmm.coarsening import resolve_coarsening
    from bayeskino.hsmm.fit import _run_gibbs

    config, _ = resolve_coarsening(config, [xpad[i, : lengths[i]] for i in range(xpad.shape[0])])
    c = config.num_chains
    k_init, k_run, k_ffbs = jax.random.split(key, 3)
    f = xpad.shape[2]
    warm = HSMMConfig(**{**_asdict(config), "num_chains": 1, "num_warmup": 50, "sampler": "gibbs"})
    dtype = jnp.float64 if config.float64 else jnp.float32
    gdraws, _ = _run_gibbs(xpad, lengths, warm, k_init, 1, False, None, dtype, speed=speed)
    gaps = frame_rank_gaps(xpad, lengths, config, speed)
    gaps = None if gaps is None else jnp.asarray(gaps, dtype)
    init = {
        "beta": np.clip(gdraws["beta"][0, -1], 1e-6, None),
        "initial": np.clip(gdraws["initial"][0, -1], 1e-6, None),
    }
    if config.ar_order > 0:
        # ar_z = Sigma^{-1/2} (A - M0) sqrt(lambda) with the Cholesky root used by the model.
        root = np.linalg.cholesky(gdraws["cov"][0, -1])
        if config.emission == "diag":
            root = np.sqrt(np.diagonal(gdraws["cov"][0, -1], axis1=1, axis2=2))[:, :, None] * np.eye(f)
        m0 = np.eye(f, config.ar_order * f + 1)
        init["ar_z"] = np.linalg.solve(root, gdraws["ar"][0, -1] - m0) * math.sqrt(config.ar_prior_precision)
    else:
        init["mean"] = gdraws["mean"][0, -1]
    init = {k: v / v.sum() if k in ("beta", "initial") else v for k, v in init.items()}
    rows = np.clip(gdraws["transition"][0, -1], 1e-6, None)
    np.fill_diagonal(rows, 1e-3 if config.duration != "geometric" else 0.9)
    init["rows"] = rows / rows.sum(1, keepdims=True)
    if config.duration == "poisson":
        init["rate"] = np.maximum(gdraws["duration"][0, -1, :, 0], 1e-2)
    if config.alpha_prior is not None:
        init["alpha"] = float(gdraws["hyper"][0, -1, 0])
    if config.gamma_prior is not None:
        init["gamma"] = float(gdraws["hyper"][0, -1, 1])
    if gaps is not None and config.boundary_hyperprior is not None:
        init["boundary"] = float(gdraws["boundary"][0, -1])
    if config.emission == "full":
        init["cov"] = gdraws["cov"][0, -1]
    else:
        init["var"] = np.diagonal(gdraws["cov"][0, -1], axis1=1, axis2=2)
    kernel = NUTS(hsmm_model, init_strategy=init_to_value(values={k: jnp.asarray(v) for k, v in init.items()}))
    mcmc = MCMC(
        kernel,
        num_warmup=config.num_warmup,
        num_samples=num_samples,
        num_chains=c,
        chain_method="sequential",
        progress_bar=progress_bar,
    )
    x = jnp.asarray(xpad)
    lens = jnp.asarray(lengths)
    mcmc.run(k_run, x, lens, config, f, gaps, extra_fields=("potential_energy",))
    s = jax.block_until_ready(mcmc.get_samples(group_by_chain=True))
    pe = np.asarray(mcmc.get_extra_fields(group_by_chain=True)["potential_energy"])
    flat = {k: v.reshape((-1, *v.shape[2:])) for k, v in s.items()}

    def derived(sample: dict[str, Array], k: Array) -> tuple:
        p = numpyro.handlers.substitute(model_parameters, data=sample)
        with numpyro.handlers.seed(rng_seed=0):
            par = p(config, f)
        tables = duration_tables(duration_family(config.duration), par["duration"], config.max_duration)
        ll = float(config.coarsening) * _emission_ll(x, par, config)
        lb = None
        if gaps is not None:
            lb = weights_from_gaps(gaps, sample.get("boundary", jnp.asarray(config.boundary_concentration, x.dtype)))
        smp, loglik = hsmm_sample(
            k,
            par["log_initial"],
            par["log_transition"],
            tables[0],
            tables[1],
            ll,
            length=lens,
            censored=config.censored,
            log_boundary=lb,
        )
        return par, smp, loglik

    keys = jax.random.split(k_ffbs, pe.size)
    par, smp, loglik = jax.jit(jax.vmap(derived))(flat, keys)

    def shaped(a: Array) -> np.ndarray:
        a = np.asarray(a)
        return a.reshape((c, -1, *a.shape[1:]))

    draws = {
        "beta": shaped(par["beta"]),
        "transition": shaped(jnp.exp(par["log_transition"])),
        "initial": shaped(jnp.exp(par["log_initial"])),
        "duration": shaped(par["duration"]),
        "mean": shaped(par["mean"]),
        "cov": shaped(par["cov"]),
        "states": shaped(smp.states),
        "log_likelihood": shaped(loglik),
        "log_joint": -pe,
        "num_segments": shaped(smp.num_segments),
        "hyper": shaped(par["hyper"]),
        # b of every draw, as the Gibbs draws hold it: the Gamma site, the fixed value, or 1 without a prior
        "boundary": shaped(flat["boundary"])
        if "boundary" in flat
        else np.full(pe.shape, config.boundary_concentration if gaps is not None else 1.0),
    }
    if config.ar_order > 0:
        draws["ar"] = shaped(par["ar"])
    return draws, {}


def _asdict(config: HSMMConfig) -> dict:
    import dataclasses

    return {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
