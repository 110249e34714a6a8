"""The segmenter comparison on replayed sonar data (small version of python -m slam.linetrials)."""

from __future__ import annotations

import math

import pytest

from slam.config import RunConfig
from slam.linetrials import (
    breakdown,
    evaluate,
    evaluate_routes,
    main,
    markdown,
    pooled,
    route_interval,
    routes_markdown,
)

KW = dict(n_runs=1, every_steps=40, max_steps=1200)


@pytest.fixture(scope="module")
def odometry_registered():
    """One short replay registered by odometry, shared by the tests that read it."""
    return evaluate(**KW)


@pytest.fixture(scope="module")
def plain_fit():
    """The same replay with each wall the weighted Hough fit (``line_drift: mean``)."""
    return evaluate(**KW, cfg=RunConfig.model_validate({"localisation": {"line_drift": "mean"}}))


def test_hough_beats_axis_point_segmenters(odometry_registered):
    stats = odometry_registered.every
    rows = {name: st.row(name) for name, st in stats.items()}
    hough, rs, sm = rows["hough"], rows["ransac"], rows["split_merge"]
    assert hough["n_walls_20pts"] >= 20
    assert hough["false_positive_rate"] < rs["false_positive_rate"]
    assert hough["false_positive_rate"] < sm["false_positive_rate"]
    assert hough["sigma_r_m"] < 0.01 and abs(hough["r_bias_m"]) < 0.005
    assert abs(hough["r_bias_m"]) < abs(rs["r_bias_m"])  # axis points sit in front of walls


def test_true_registration_leaves_the_segmenters_own_error(plain_fit):
    """Registered by the true poses, the Hough walls lose the odometry's drift: their angle
    error drops below the odometry-registered one (with no drift the refit is the fit)."""
    odo = plain_fit[0]["hough"].row("hough")
    true = evaluate(**KW, registration="true")[0]["hough"].row("hough")
    assert true["n_walls_20pts"] >= 20
    assert true["sigma_alpha_deg"] < 0.8 * odo["sigma_alpha_deg"]
    assert true["sigma_alpha_deg"] < 1.0 and true["sigma_r_m"] < 0.01


def test_the_lines_the_ekf_takes_are_rarely_false_and_every_false_one_has_a_cause(
    odometry_registered,
):
    """The EKF takes long, well-supported lines only: far fewer of the Hough vote's are
    false than of all its lines (most false ones are short). Every false positive is put
    down to one cause."""
    stats, usable, in_view = odometry_registered
    for table in (stats, usable, in_view):
        for st in table.values():
            assert sum(st.causes.values()) == st.false_positives
            assert st.lines >= st.false_positives + len(st.alpha_err)
    every, taken = stats["hough"].row("hough"), usable["hough"].row("hough")
    assert taken["lines"] >= 10 and taken["lines"] < every["lines"]
    assert taken["false_positive_rate"] < 0.5 * every["false_positive_rate"]
    assert taken["n_walls_20pts"] == taken["lines"] - usable["hough"].false_positives


def test_the_lines_the_ekf_takes_have_returns_since_its_last_extraction():
    """The EKF does not take a wall whose returns all came before its last extraction (it
    fused them then: ``update_min_new_points``), and neither does the table. Driven by the
    true pose, the replayed path does not depend on the localiser's thresholds, so both
    configurations segment the same buffers."""

    def tables(n_new):
        loc = {"pose_source": "truth", "update_min_new_points": n_new}
        return evaluate(**KW, cfg=RunConfig.model_validate({"localisation": loc}))

    any_age, fresh = tables(0), tables(1)
    assert any_age[0]["hough"].lines == fresh[0]["hough"].lines > 0
    assert 0 < fresh[1]["hough"].lines < any_age[1]["hough"].lines


def test_walls_in_view_lose_the_drift_since_the_robot_left_the_others(odometry_registered):
    """A wall with no return among the newest readings is the buffer's memory of a wall the
    robot has left: the odometry's drift since is in its error, so the walls in view are the
    more accurate (measured on this replay: 0.64 deg against 0.82 for all walls). The lines
    the EKF takes are among them."""
    every, taken, in_view = (t["hough"].row("hough") for t in odometry_registered)
    assert 0 < in_view["lines"] < every["lines"] and taken["lines"] <= in_view["lines"]
    assert in_view["n_walls_20pts"] >= 20
    assert in_view["sigma_alpha_deg"] < 0.9 * every["sigma_alpha_deg"]


def test_another_buffer_is_judged_on_the_same_path_with_the_configured_thresholds(
    odometry_registered,
):
    """``scan`` is the buffer segmented: the search's 3 m and full turn kept after F0 is
    found, instead of the localiser's 1.5 m and a quarter turn (the replayed path is the
    same), give the Hough vote more lines. ``cfg``'s thresholds pick the lines the EKF would
    take, and the second table says which."""
    cfg = RunConfig.model_validate({"localisation": {"update_min_points": 25}})
    scan = cfg.localisation.scan.model_copy(update={"track_length_m": None, "track_turn_rad": None})
    tables = evaluate(**KW, cfg=cfg, scan=scan)
    assert tables[0]["hough"].lines > odometry_registered[0]["hough"].lines > 0
    assert "lines the EKF would take (>= 25 points" in markdown(tables, cfg)


def test_bad_input_is_one_line_and_exit_code_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("localisation:\n  scan:\n    turn_rad: -1\n")
    assert main(["--config", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "localisation.scan.turn_rad" in err[0]
    with pytest.raises(SystemExit) as stop:
        main(["--buffer-turn-rad", "nan"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--buffer-turn-rad must be a positive number" in err[0]
    with pytest.raises(SystemExit) as stop:
        main(["--routes", "0"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--routes" in err[0] and "must be positive" in err[0]


def test_the_walk_refit_claims_the_angle_error_the_fit_leaves_out(odometry_registered, plain_fit):
    """The Hough fit takes a wall's returns as independent, so its claimed sigma_alpha leaves
    out the odometry drift they share (measured: 218 times too small in variance); refitted
    as a random walk (``line_drift: walk``, the default) the claim fits the errors (0.68) and
    they shrink."""
    walk = odometry_registered[0]["hough"].row("hough")
    fit = plain_fit[0]["hough"].row("hough")
    assert walk["n_walls_20pts"] >= 20
    assert fit["alpha_nees"] > 20
    assert 0.3 < walk["alpha_nees"] < 2.0
    assert walk["sigma_alpha_deg"] < fit["sigma_alpha_deg"]


def test_routes_of_several_seeds_pool_into_one_table():
    """``--routes``: each seed's own run is replayed; the routes differ, their pooled table is
    the sum of theirs, and processes do not change a figure."""
    cfg = RunConfig(duration_s=30.0, seed=3)
    routes = evaluate_routes(2, 1, cfg=cfg, workers=2)
    assert [s for s, _ in routes] == [3, 4]
    assert routes == evaluate_routes(2, 1, cfg=cfg, workers=1)
    (_, a), (_, b) = routes
    assert a.every["hough"].alpha_err != b.every["hough"].alpha_err  # two paths
    both = pooled([a, b])
    for name in ("hough", "ransac", "split_merge"):
        for mine, x, y in zip(both, a, b, strict=True):
            assert mine[name].lines == x[name].lines + y[name].lines
            assert mine[name].alpha_err == x[name].alpha_err + y[name].alpha_err
            assert mine[name].causes == x[name].causes + y[name].causes
    # Resampled, the interval runs from the lower route's (drawn twice: a pooled variance is
    # never below both routes') to at least the upper one's.
    lo, hi = route_interval(routes)
    per = [t.every["hough"].row("hough")["sigma_alpha_deg"] for t in (a, b)]
    assert lo == pytest.approx(min(per)) and hi >= max(per) - 1e-9
    assert "| route seed |" in routes_markdown(routes)


def test_the_walls_split_by_length_and_view_account_for_all_of_them(odometry_registered):
    """The breakdown's four parts are the walls with >= 20 points, their squared angle error
    all of it; the walls in view agree with the in-view table, and those left are the less
    accurate (the odometry's drift since)."""
    every, in_view = odometry_registered.every["hough"], odometry_registered.in_view["hough"]
    parts = breakdown(every)
    assert sum(p["n"] for p in parts) == len(every.alpha_err) >= 20
    assert sum(p["share"] for p in parts) == pytest.approx(1.0)
    assert sum(p["error_share"] for p in parts) == pytest.approx(1.0)
    long_seen, long_left, short_seen, short_left = parts
    assert long_seen["n"] + short_seen["n"] == len(in_view.alpha_err)
    seen = [p for p in (long_seen, short_seen) if p["n"]]
    left = [p for p in (long_left, short_left) if p["n"]]

    def rms(ps):
        return math.sqrt(sum(p["n"] * p["rms_deg"] ** 2 for p in ps) / sum(p["n"] for p in ps))

    assert rms(left) > rms(seen)
    assert "by length and view" in markdown(odometry_registered)
