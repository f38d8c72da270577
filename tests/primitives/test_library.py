"""The primitive library: structure, save/reload, the shake, the score rules, the CLI."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bayeskino.containers.primitives import CNMPConfig, PrimitiveLibrary
from bayeskino.errors import ConfigError, ScoreError, ValidationError
from bayeskino.io import load, save
from bayeskino.primitives import (
    build_library,
    extract,
    load_network,
    posterior_from_labels,
    predict,
    with_variant_std,
)
from bayeskino.primitives.library import REGENERATION_ATOL, REGENERATION_RTOL, regenerate_variants
from bayeskino.primitives.smoothing import smooth_paths
from bayeskino.primitives.variants import score_rule

LIB_CONFIG = CNMPConfig(
    encoder_widths=(32, 32),
    decoder_widths=(32, 32),
    latent_size=32,
    num_phase=150,
    steps=300,
    batch_size=8,
    num_targets=16,
    phase_features=16,
)


@pytest.fixture(scope="module")
def place_library(bartender):
    return build_library(bartender, posterior_from_labels(bartender, "place"), LIB_CONFIG, seed=0, num_variants=12)


def test_library_structure(place_library, bartender):
    lib = place_library
    assert lib.slice_name == "place"
    assert [bartender.phase_names[s] for s in lib.states] == ["lift", "to_shake", "shake", "carry", "place"]
    e = lib.endpoints()
    assert e.shape == (5, 12, 7)
    np.testing.assert_allclose(lib.scores().sum(1), 1.0, atol=1e-12)
    for s in lib.states:
        for v in lib.variants_of(s):
            assert v.dq.shape == (150, 7)
            assert np.all(v.dq[0] == 0)
    # the endpoint distribution is the observed endpoints' mean (and a shrunk covariance)
    inst = extract(bartender, posterior_from_labels(bartender, "place"))
    for k, s in enumerate(lib.states):
        obs = np.stack([i.dq[-1] for i in inst if i.state == s])
        np.testing.assert_allclose(lib.endpoint_mean[k], obs.mean(0), atol=1e-12)
    assert all(lib.variance_scale > 0)
    assert {"3/raw_cov90", "3/cal_cov90", "3/n_verify"} <= set(lib.calibration)
    assert lib.num_instances.tolist() == [5] * 5


@pytest.mark.statistical
def test_variant_endpoints_are_draws_of_the_endpoint_distribution(place_library):
    """The 5 x 12 variant endpoints' squared Mahalanobis distances sum to a chi2(5 * 12 * 7) value.

    (A variant ending at its endpoint is exact by construction and proves nothing.) Two-sided at
    0.1 %, so a correct sampler fails one seed in 1000 (seed 0 here). Bugs it catches (tried):
    endpoints drawn with the standard deviations for the variances, with the covariance's diagonal
    only, or with one seed reused for every type (the same standardised draws).
    """
    from scipy.stats import chi2

    lib = place_library
    e = lib.endpoints()  # (K, n_e, J)
    d = e - lib.endpoint_mean[:, None, :]
    m2 = np.einsum("knj,kji,kni->kn", d, np.linalg.inv(lib.endpoint_cov), d)
    dof = m2.size * e.shape[-1]
    assert chi2.ppf(0.0005, dof) < m2.sum() < chi2.ppf(0.9995, dof), (m2.sum(), dof)
    assert all(not np.allclose(m2[0], m2[k]) for k in range(1, m2.shape[0]))


def test_saved_library_reloads_and_predicts_identically(place_library, tmp_path):
    lib = place_library
    path = save(lib, tmp_path / "lib.npz")
    back = load(path, PrimitiveLibrary)
    s = lib.states[2]
    e = lib.endpoint_mean[2]
    a = predict(lib, s, e)
    b = predict(back, s, e)
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.std, b.std)
    # and the rebuilt network regenerates the stored variants to float32 rounding (the promise of
    # regenerate_variants), smoothed with the type's window
    v = back.variants_of(s)[3]
    window = int(back.calibration[f"{s}/smooth_window"])
    np.testing.assert_allclose(
        smooth_paths(predict(back, s, v.endpoint).mean, window), v.dq, rtol=REGENERATION_RTOL, atol=REGENERATION_ATOL
    )
    net = load_network(back)
    assert net.keys == lib.states
    with pytest.raises(ValidationError, match="no primitive type 99"):
        predict(back, 99, e)
    with pytest.raises(ValidationError, match="shape \\(7,\\)"):
        predict(back, s, e[:3])


def test_regenerated_variants_match_the_stored_ones_to_float32_rounding(place_library, tmp_path):
    back = load(save(place_library, tmp_path / "lib.npz"), PrimitiveLibrary)
    for s in back.states:
        stored = np.stack([v.dq for v in back.variants_of(s)])
        again = regenerate_variants(back, s)
        np.testing.assert_allclose(again, stored, rtol=REGENERATION_RTOL, atol=REGENERATION_ATOL, err_msg=f"type {s}")
        # the tolerance is far below the variants' own spread: a wrong endpoint or window fails it
        spread = np.abs(stored - stored.mean(0)).max()
        assert spread > 1e3 * REGENERATION_ATOL
        wrong = regenerate_variants(back, back.states[(back.states.index(s) + 1) % len(back.states)])
        assert np.abs(wrong - stored).max() > 1e3 * REGENERATION_ATOL
    with pytest.raises(ValidationError, match="no primitive type 99"):
        regenerate_variants(back, 99)


def test_predict_with_extra_observations(place_library):
    lib = place_library
    s = lib.states[3]
    e = lib.endpoint_mean[3]
    ctx = np.array([[0.5, *(0.5 * e)], [1.0, *e]])
    p = predict(lib, s, ctx)
    assert np.max(np.abs(p.mean[-1] - e)) < 0.01 and np.all(p.mean[0] == 0)
    assert np.all(p.std > 0)


def test_calibration_brings_the_verification_coverage_to_nominal(place_library):
    """Pooled over the types' verification instances, calibrated 90/95 % coverage is nominal, raw is not.

    (Comparing predict's calibrated σ with raw σ · sqrt(scale) restated the formula.) The report's
    coverages are computed from the verification z-scores; the pooled scale is fitted to them, so
    the pooled calibrated coverage must land within 3 points of nominal while the raw few-demo model
    is overconfident. Bugs it catches: the scale inverted or applied to σ instead of σ², a scale
    fitted to the training instances instead of the verification ones, coverage of the wrong level.
    """
    lib = place_library
    n = np.array([lib.calibration[f"{s}/n_verify"] for s in lib.states])
    assert n.sum() >= 5
    assert np.all(lib.variance_scale == lib.variance_scale[0])  # "pooled": one scale for the library
    assert lib.variance_scale[0] > 1.0  # the raw model is overconfident: calibration widens
    for level in (90, 95):
        cal = np.average([lib.calibration[f"{s}/cal_cov{level}"] for s in lib.states], weights=n)
        raw = np.average([lib.calibration[f"{s}/raw_cov{level}"] for s in lib.states], weights=n)
        assert abs(cal - level / 100) <= 0.03, (level, cal)
        assert raw < cal, (level, raw, cal)
    e = lib.endpoint_mean[3]
    assert np.all(predict(lib, lib.states[3], e).std > predict(lib, lib.states[3], e, calibrated=False).std)


def _shake_metrics(dq: np.ndarray, duration: float, dt: float, joint: int) -> tuple[float, float]:
    """Peak frequency (Hz) and amplitude (rad) of the oscillation of one joint after restoring duration."""
    n = round(duration / dt) + 1
    u = np.linspace(0, 1, dq.shape[0])
    x = np.interp(np.linspace(0, 1, n), u, dq[:, joint])
    x = x - np.linspace(x[0], x[-1], n)
    f = np.fft.rfftfreq(n, dt)
    spec = np.fft.rfft(x - x.mean())
    peak = f[1:][np.argmax(np.abs(spec[1:]))]
    band = np.where((f > 1.5) & (f < 5.0), spec, 0)
    return float(peak), float(np.sqrt(2) * np.fft.irfft(band, n).std())


def test_the_shake_survives(place_library, bartender):
    lib = place_library
    shake = bartender.phase_names.index("shake")
    k = lib.state_index(shake)
    dt = bartender.demos[0].dt
    inst = [i for i in extract(bartender, posterior_from_labels(bartender, "place")) if i.state == shake]
    for joint in (3, 5):  # elbow and wrist
        demo_amp = np.mean([_shake_metrics(i.dq, i.duration, dt, joint)[1] for i in inst])
        for v in lib.variants_of(shake):
            peak, amp = _shake_metrics(v.dq, float(lib.mean_duration[k]), dt, joint)
            assert 2.0 <= peak <= 4.0, (joint, peak)
            assert amp >= 0.7 * demo_amp, (joint, amp, demo_amp)


def test_smoothing_windows_follow_each_type_s_band(place_library, bartender):
    """The shake (many cycles per segment) gets a narrower window than every slower type, and smoothing takes out
    the network's grid jitter: the stored variants' largest second difference is below the raw mean's."""
    lib = place_library
    shake = bartender.phase_names.index("shake")
    widest = round(lib.config.smooth_window * lib.config.num_phase) | 1
    windows = {s: int(lib.calibration[f"{s}/smooth_window"]) for s in lib.states}
    assert all(windows[s] > windows[shake] for s in lib.states if s != shake), windows
    assert max(windows.values()) == widest
    for s in lib.states:
        if windows[s]:
            for v in lib.variants_of(s)[:3]:
                raw = predict(lib, s, v.endpoint).mean
                assert np.abs(np.diff(v.dq, 2, axis=0)).max() < np.abs(np.diff(raw, 2, axis=0)).max()


def test_score_rules_on_the_library(place_library):
    losses = place_library.losses()
    assert np.all(losses < 0)  # calibrated σ in rad is far below 1/sqrt(2π)
    with pytest.raises(ScoreError, match="L > 0"):
        score_rule("inverse")(losses[0])


def test_bad_library_input(bartender):
    post = posterior_from_labels(bartender, "place")
    with pytest.raises(ConfigError, match="n_e"):
        build_library(bartender, post, LIB_CONFIG, seed=0, num_variants=0)
    with pytest.raises(ConfigError):
        build_library(bartender, post, LIB_CONFIG, seed=0, score="nope")


def test_cli_train(bartender, tmp_path):
    from typer.testing import CliRunner

    from bayeskino.cli._app import _register, app

    _register()
    bartender.save(str(tmp_path / "demos.npz"))
    save(posterior_from_labels(bartender, "reset"), tmp_path / "post.npz")
    res = CliRunner().invoke(
        app,
        [
            "train",
            "--posterior",
            str(tmp_path / "post.npz"),
            "--demos",
            str(tmp_path / "demos.npz"),
            "--out",
            str(tmp_path / "lib.npz"),
            "--steps",
            "5",
            "--num-phase",
            "40",
            "--num-variants",
            "3",
        ],
    )
    assert res.exit_code == 0, res.output
    lib = load(tmp_path / "lib.npz", PrimitiveLibrary)
    assert lib.slice_name == "reset" and lib.endpoints().shape == (3, 3, 7)
    res = CliRunner().invoke(
        app,
        [
            "train",
            "--posterior",
            str(tmp_path / "missing.npz"),
            "--demos",
            str(tmp_path / "demos.npz"),
            "--out",
            str(tmp_path / "x.npz"),
        ],
    )
    assert res.exit_code == 2


def test_replace_config_keeps_weights_loadable(place_library):
    bad = replace(place_library, config=replace(LIB_CONFIG, latent_size=8))
    with pytest.raises(ValidationError, match="does not match"):
        load_network(bad)


def test_fig5_panels_plot():
    pytest.importorskip("matplotlib")
    from bayeskino.viz.primitives import PrimitivePanel, plot_primitives

    paths = [np.cumsum(np.full((10, 3), 0.01), 0) + j * 0.01 for j in range(3)]
    fig = plot_primitives([PrimitivePanel("a", paths, paths[:1], np.array([0.2, 0.3, 0.5]))] * 2)
    assert len(fig.axes) == 2
    with pytest.raises(ValidationError, match="\\(T, 3\\)"):
        plot_primitives([PrimitivePanel("bad", [np.zeros((5, 2))])])
    with pytest.raises(ValidationError):
        plot_primitives([])


def test_variants_store_their_calibrated_std_and_it_round_trips(place_library, tmp_path):
    """Variant.std is the calibrated σ of predict() at the variant's endpoint; saved and reloaded; refilled."""
    back = load(save(place_library, tmp_path / "lib.npz"), PrimitiveLibrary)
    for s in back.states:
        for v, w in zip(place_library.variants_of(s), back.variants_of(s), strict=True):
            assert w.std is not None and w.std.shape == w.dq.shape
            np.testing.assert_array_equal(w.std, v.std)
        v = back.variants_of(s)[2]
        pred = predict(back, s, v.endpoint)
        np.testing.assert_allclose(v.std, pred.std, rtol=REGENERATION_RTOL, atol=REGENERATION_ATOL)
        # the calibrated σ, not the raw one (the variance scale is not 1 on this library)
        raw = predict(back, s, v.endpoint, calibrated=False).std
        assert np.abs(raw - v.std).max() > 1e2 * REGENERATION_ATOL
    # an old artifact (std=None) gets its σ back from the weights
    old = replace(back, variants=tuple(replace(v, std=None) for v in back.variants))
    filled = with_variant_std(old)
    for v, w in zip(back.variants, filled.variants, strict=True):
        np.testing.assert_allclose(w.std, v.std, rtol=REGENERATION_RTOL, atol=REGENERATION_ATOL)
    assert with_variant_std(back) is back
