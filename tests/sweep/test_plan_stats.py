import json

import numpy as np
import pytest
from scipy import stats as scipy_stats

from armvision.io import InputError
from armvision.sweep import results
from armvision.sweep.plan import CLEAN, Unit, UnitStore, make_spec
from armvision.sweep.stats import aggregate, flatten, spread


def test_spread_is_the_student_t_interval_of_the_mean():
    s = spread([1.0, 2.0, 3.0, float("nan")])
    assert s["n"] == 3 and s["mean"] == pytest.approx(2.0) and s["std"] == pytest.approx(1.0)
    half = 4.3026527 / np.sqrt(3)  # t(0.975, 2), from the t table
    np.testing.assert_allclose(s["ci95"], [2.0 - half, 2.0 + half], rtol=1e-7)
    assert spread([5.0])["ci95"] is None and spread([5.0])["mean"] == 5.0
    assert spread([])["n"] == 0 and spread([None])["mean"] is None


def test_interval_covers_the_mean_about_95_percent_of_the_time(rng):
    # 2000 sweeps of 5 seeds each from a known distribution.
    hits = 0
    for _ in range(2000):
        low, high = spread(rng.normal(3.0, 2.0, size=5))["ci95"]
        hits += low <= 3.0 <= high
    assert 0.93 < hits / 2000 < 0.97
    assert scipy_stats.t.ppf(0.975, 4) == pytest.approx(2.776, abs=1e-3)


def test_flatten_keeps_numbers_only():
    metrics = {"q2": {"rmse": 0.1, "max": 1}, "found": True, "note": "x", "none": None}
    assert flatten(metrics) == {"q2 rmse": 0.1, "q2 max": 1.0, "found": 1.0}


def record(task, seed, ours, seed_value, condition=CLEAN):
    return {
        "task": task,
        "seed": seed,
        "condition": condition,
        "title": f"task {task}",
        "metrics": {"ours": {"mean": ours}, "seed": {"mean": seed_value}, "frames": 30},
        "seconds": 0.5,
        "result_bytes": 100,
    }


def test_aggregate_pools_seeds_whatever_order_they_finished_in():
    records = [record("3.1", s, 0.01 * (s + 1), 1.0 + s) for s in range(4)]
    forward = aggregate(records, ("ours", "seed"))
    backward = aggregate(records[::-1], ("ours", "seed"))
    assert json.dumps(forward) == json.dumps(backward)
    table = forward["3.1"][CLEAN]
    assert set(table) == {"mean"}  # run figures (frames) are not a method's
    assert table["mean"]["ours"]["mean"] == pytest.approx(0.025)
    assert table["mean"]["seed"]["n"] == 4
    only_ours = aggregate(records, ("ours",))["3.1"][CLEAN]["mean"]
    assert set(only_ours) == {"ours"}


def test_summary_and_units_csv_from_records(tmp_path):
    spec = make_spec("3.1,2.1", 2, duration=1.0)
    records = {
        Unit("3.1", 0): record("3.1", 0, 0.01, 1.0),
        Unit("3.1", 1): record("3.1", 1, 0.03, 2.0),
        Unit("2.1", 0): record("2.1", 0, 0.2, 3.0),
    }
    figures = results.summary(spec, records, {Unit("2.1", 1): "ValueError: boom"})
    assert figures["units"] == {"total": 4, "done": 3, "failed": 1}
    assert figures["failed"] == [{"unit": "2.1/clean/seed-1", "error": "ValueError: boom"}]
    assert "Student-t" in figures["interval"]
    assert figures["tasks"]["3.1"]["conditions"][CLEAN]["mean"]["ours"]["mean"] == 0.02
    lines = results.units_csv(spec, records).splitlines()
    assert lines[0] == "task,condition,seed,method,unit_seconds,mean"
    assert lines[1:] == [
        "3.1,clean,0,ours,0.500,0.01",
        "3.1,clean,0,seed,0.500,1",
        "3.1,clean,1,ours,0.500,0.03",
        "3.1,clean,1,seed,0.500,2",
        "2.1,clean,0,ours,0.500,0.2",
        "2.1,clean,0,seed,0.500,3",
    ]
    results.write(tmp_path, spec, figures, "\n".join(lines))
    page = (tmp_path / "report.html").read_text()
    assert "0.02 [" in page and "ValueError: boom" in page and "data:image/png" in page


def test_units_are_kept_and_a_folder_with_other_settings_is_refused(tmp_path):
    spec = make_spec("3.1", 2, duration=1.0)
    store = UnitStore(tmp_path / "s")
    store.check(spec)
    assert not (tmp_path / "s").exists()  # checking writes nothing
    store.open(spec)
    unit = Unit("3.1", 1)
    assert store.load(unit) is None
    store.save(unit, record("3.1", 1, 0.1, 1.0))
    assert store.load(unit)["metrics"]["ours"]["mean"] == 0.1
    assert [p.name for p in unit.path(store.out).parent.iterdir()] == ["seed-1.json"]
    store.check(make_spec("3.1", 5, duration=1.0))  # more seeds: the same sweep, grown
    with pytest.raises(InputError, match="other settings"):
        store.check(make_spec("3.1", 2, duration=2.0))
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "x.txt").write_text("x")
    with pytest.raises(InputError, match="not an armvision sweep"):
        UnitStore(tmp_path / "other").check(spec)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"seeds": 0}, "--seeds must be at least 1"),
        ({"methods": "ours,best"}, "unknown method 'best'"),
        ({"robustness": "fog"}, "unknown robustness condition 'fog'.*gaussian_noise"),
        ({"robustness": "jpeg-6"}, "unknown robustness condition 'jpeg-6'"),
        ({"robustness": ","}, "--robustness is empty"),
        ({"duration": 0.0}, "--duration"),
        ({"tasks": "9.9"}, "unknown task"),
    ],
)
def test_bad_specs(kwargs, message):
    args = {"tasks": "3.1", "seeds": 2, **kwargs}
    with pytest.raises(InputError, match=message):
        make_spec(args.pop("tasks"), args.pop("seeds"), **args)


def test_units_are_keyed_by_task_seed_and_condition():
    spec = make_spec("3.1,4.2", 2)
    units = spec.units()
    assert [u.key for u in units] == [
        "4.2/clean/seed-0",
        "4.2/clean/seed-1",
        "3.1/clean/seed-0",
        "3.1/clean/seed-1",
    ]  # the costliest task first
    assert Unit("2.1", 3, "blur-2").key == "2.1/blur-2/seed-3"


def test_progress_line_shows_done_failed_running_and_time_left():
    import io

    from armvision.sweep.cluster import SweepProgress

    stream = io.StringIO()
    progress = SweepProgress(10, stream)
    progress.update(0, 0, 2, 0)
    progress.update(3, 1, 2, 4)
    progress.update(3, 1, 2, 4)  # unchanged: not repeated off a terminal
    progress.update(9, 1, 0, 10)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 3
    assert "0/10 done, 0 failed, 2 running" in lines[0] and "after the first unit" in lines[0]
    assert "3/10 done, 1 failed, 2 running" in lines[1] and " left" in lines[1]
    assert "9/10 done, 1 failed, 0 running" in lines[2] and "done in" in lines[2]


def test_the_same_value_at_every_seed_has_exactly_no_spread():
    from armvision.report.sweep_page import seed_independent

    s = spread([0.1 + 0.2] * 3)  # a mean of equal floats can round off them
    assert s["mean"] == 0.1 + 0.2 and s["std"] == 0.0 and s["ci95"] == [s["mean"], s["mean"]]
    assert seed_independent({"rmse": {"ours": s, "seed": spread([2.0] * 3)}})
    assert not seed_independent({"rmse": {"ours": spread([1.0, 2.0]), "seed": s}})


def test_robustness_conditions_follow_the_clean_images():
    spec = make_spec("2.1", 1, robustness="jpeg-2, pixelate,jpeg-2")
    assert spec.conditions == ("clean", "jpeg-2", *(f"pixelate-{s}" for s in range(1, 6)))
    assert [u.key for u in spec.units()][:2] == ["2.1/clean/seed-0", "2.1/jpeg-2/seed-0"]


def test_plug_ins_are_reported_kept_in_the_settings_and_handed_to_each_unit():
    from armvision.sweep.plan import make_spec

    plugin = "mine=/abs/mine.py:Factory"
    spec = make_spec("2.1", 2, duration=1.0, plugins=[plugin], method_timeout=3.0)
    assert spec.methods == ("ours", "seed", "mine")
    assert spec.settings()["plugins"] == [plugin]
    assert spec.unit_options() == {"plugins": [plugin], "method_timeout_s": 3.0}
    assert make_spec("2.1", 2, methods="mine", plugins=[plugin]).methods == ("mine",)
    # A sweep without plug-ins keeps the settings it had before they existed.
    plain = make_spec("2.1", 2, duration=1.0)
    assert plain.settings() == {"duration_s": 1.0, "options": {}}
    assert plain.unit_options() == {}
