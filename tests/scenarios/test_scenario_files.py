import json
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimation.attitude import CorrectionConfig
from estimation.config import to_toml
from nmpc.problem import PlannerConfig
from nmpc.solvers import IpoptOptions, SqpOptions
from scenarios.cli import main
from scenarios.config import ScenarioError
from scenarios.describe import reference
from scenarios.experiments import EXPERIMENTS
from scenarios.scenario import from_data, load, shipped

GOOD = (shipped()["paper-6.1a"]).read_text()
DOCS = Path(__file__).resolve().parents[2] / "docs" / "scenarios.md"


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_every_shipped_scenario_loads_and_converts_degrees():
    names = set(shipped())
    expected = {
        "tracking-1uav",
        "tracking-6.2a",
        "tracking-6.2c",
        "paper-6.1a",
        "paper-6.1c",
        "paper-6.2a",
        "paper-6.2b",
        "paper-6.2c",
    }
    expected |= {f"paper-6.1b-{i}" for i in range(1, 5)} | {f"paper-6.1d-{i}" for i in range(1, 5)}
    assert expected <= names
    for name in names:
        sc = load(name)
        assert sc.name == name and sc.description
    a = load("paper-6.1b-1").config.uavs[0].attitude
    assert a.systematic == pytest.approx([math.radians(0.3)] * 3)
    assert "systematic_deg" not in type(a).model_fields


def test_the_tables_are_the_objects_the_code_takes():
    cfg = load("tracking-6.2a").config
    assert isinstance(cfg.planner, PlannerConfig) and isinstance(cfg.planner.options, IpoptOptions)
    assert isinstance(load("paper-6.1a").config.correction, CorrectionConfig)
    # the planner's sizes follow the scenario unless given
    assert cfg.planner.n_uav == 2 and cfg.planner.uav.T_s == cfg.time.dt
    assert cfg.planner.sigma_theta == cfg.uavs[0].sensor.sigma_theta


@pytest.mark.parametrize(
    "edit, key",
    [
        (lambda s: s.replace("[time]", "[time"), "malformed TOML"),
        (lambda s: s.replace("duration = 1000.0   # s\n", ""), "time.duration: missing required key"),
        (
            lambda s: s.replace("[time]", "[time]\nspeed = 3"),
            "time.speed: unknown key (allowed here: dt, duration)",
        ),
        (
            lambda s: s.replace("range_random_std = 5.0", "range_random_std = -5.0", 1),
            "uavs[0].target_sensor.range_random_std = -5.0: must be > 0",
        ),
        (
            lambda s: s.replace('solver = "gauss-newton"', "solver = 3"),
            "correction.solver = 3: must be one of",
        ),
        (lambda s: s.replace("runs = 100", "runs = 1.5"), "monte_carlo.runs = 1.5: must be an integer"),
        (lambda s: s.replace("dt = 1.0 ", "dt = 500.0 "), "time.dt = 500.0: must be <= 100"),
        (
            lambda s: s.replace("rtk_std = [1.0, 1.0, 1.0]", "rtk_std = [1.0, 1.0]"),
            "uavs[0].rtk_std: must be a list of 3 numbers",
        ),
        (
            lambda s: s.replace('model = "cv"', 'model = "ukf"'),
            "filter.model = 'ukf': must be one of 'cv', 'imm'",
        ),
        (
            lambda s: s.replace('model = "cv"', 'model = "cv"\nbias = "consider"'),
            'filter.bias = "consider": the attitude experiment takes only "white"',
        ),
        # a key of the other variant of a tagged table
        (
            lambda s: s.replace('model = "cv"', 'model = "cv"\nct_rate_deg = 0.2'),
            "filter.ct_rate_deg: unknown key",
        ),
        (
            lambda s: s.replace('model = "constant"', 'model = "imu"'),
            "uavs[0].attitude.systematic_deg: unknown key (allowed here: gyro_bias_rw_density,",
        ),
        # a _deg key is named as written, its limit in degrees
        (
            lambda s: s.replace('model = "cv"', 'model = "imm"\nct_rate_deg = 100.0'),
            "filter.ct_rate_deg = 100.0: must be <= 90",
        ),
        (
            lambda s: s.replace("systematic_deg = [0.05, 0.05, 0.05]", "systematic_deg = [0.05, nan, 0.05]"),
            "uavs[0].attitude.systematic_deg[1] = nan: must be finite",
        ),
        (
            lambda s: s.replace('name = "paper-6.1a"', 'name = "../../etc"'),
            "name: '../../etc' is not a valid name",
        ),
        (lambda s: s.replace('name = "paper-6.1a"', 'name = "/tmp/x"'), "name: '/tmp/x' is not a valid name"),
        (lambda s: s.replace('experiment = "attitude"', ""), "experiment: missing required key"),
        (
            lambda s: s.replace("transient_s = 100.0", "transient_s = 5000.0"),
            "metrics.transient_s = 5000 s: must be <",
        ),
        (lambda s: s.replace("dt = 1.0 ", "dt = 0.001 ") + "\n", None),  # 1e6 steps: the limit itself
        (
            lambda s: s.replace("duration = 1000.0", "duration = 1e6").replace("dt = 1.0 ", "dt = 0.001 "),
            "time.duration / dt = 1e+09 steps: must be <= 1000000 steps per run",
        ),
        (
            lambda s: s.replace("runs = 100", "runs = 100000000"),
            "monte_carlo.runs = 100000000: must be <= 100000",
        ),
        (
            lambda s: s.replace("dt = 1.0 ", "dt = 3.0 "),
            "time.duration = 1000 s: must be a whole number of steps",
        ),
        (
            lambda s: s.replace('experiment = "attitude"', 'experiment = ["attitude"]'),
            "experiment = ['attitude']",
        ),
        (lambda s: s.replace("dt = 1.0 ", "dt = true "), "time.dt = true: must be a number"),
        (lambda s: s.replace('model = "cv"', "model = 3"), "filter.model = 3: must be one of 'cv', 'imm'"),
    ],
)
def test_malformed_scenarios_give_one_line_errors_naming_the_key(tmp_path, capsys, edit, key):
    path = _write(tmp_path, edit(GOOD))
    if key is None:
        load(path)
        return
    with pytest.raises(ScenarioError) as e:
        load(path)
    msg = str(e.value)
    assert key in msg and "\n" not in msg
    # the command line exits with 2 and prints that line, no traceback
    assert main(["run", path, "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert key in err and "Traceback" not in err and err.count("\n") == 1


@pytest.mark.parametrize(
    "override, key",
    [
        ("planner.n_uav=3", "planner.n_uav = 3: must equal the number of [[uavs]] (2)"),
        ('planner.options.hessian="bfgs"', "planner.options.hessian = 'bfgs': must be one of"),
        ('planner.solver="newton"', "planner.solver = 'newton': must be one of 'ipopt', 'gradient'"),
        ("planner.uav.dv_max=200", "planner.uav.dv_max = 200 m/s: must be below v0 (100 m/s)"),
        ("planner.uav.T_s=1", "planner.uav.T_s = 1 s: must equal time.dt (0.5 s)"),
        ("planner.horizon=0", "planner.horizon = 0: must be >= 1"),
        ("filter.mu0=[0.5, 0.5, 0.5]", "filter.mu0 = [0.5, 0.5, 0.5]: must sum to 1"),
        ("target.turns.0.end=100", "target.turns[0].end = 100 s: must be after start (350 s)"),
        ('uavs.1.name="UAV1"', "uavs: names must be unique"),
        ("uavs=[]", "uavs: must have at least 1 entry"),
        ("filter=3", "filter = 3: must be a table"),
        (
            "uavs.0.start.0=5",
            "--set uavs.0.start.0: uavs.0.start is a list; set it whole (--set uavs.0.start=[...])",
        ),
    ],
)
def test_planner_and_tracking_tables_are_validated_by_their_own_objects(override, key):
    with pytest.raises(ScenarioError) as e:
        load("tracking-6.2a", [override])
    assert key in str(e.value)


def test_a_filter_table_without_model_is_the_experiments_default_filter():
    assert load("paper-6.1a", ["filter.q=2e-6"]).config.filter.model == "cv"
    data = tomllib.loads(shipped()["tracking-6.2a"].read_text())
    del data["filter"]
    assert from_data(data, "test").config.filter.model == "imm"
    assert from_data(data, "test", ["filter.init_vel_std=20"]).config.filter.model == "imm"


def test_the_planner_is_configurable_from_a_file_and_the_command_line():
    cfg = load(
        "tracking-6.2a", ["planner.horizon=13", 'planner.solver="sqp"', 'planner.options.hessian="exact"']
    ).config
    assert cfg.planner.horizon == 13 and cfg.planner.options == SqpOptions(hessian="exact")
    assert load(
        "tracking-6.2a", ["planner.uav.omega_max_deg=10"]
    ).config.planner.uav.omega_max == pytest.approx(math.radians(10))
    with pytest.raises(ScenarioError, match="planner: unknown key"):
        load("paper-6.1a", ["planner.horizon=13"])


def test_overrides_are_validated_like_the_file():
    sc = load("paper-6.1a", ["correction.prior_weight=0", "uavs.0.attitude.systematic_deg=[0.3, 0.3, 0.3]"])
    assert sc.config.correction.prior_weight == 0.0
    with pytest.raises(ScenarioError, match=r"correction.prior_weight = -1: must be >= 0"):
        load("paper-6.1a", ["correction.prior_weight=-1"])
    with pytest.raises(ScenarioError, match="uavs.5"):
        load("paper-6.1a", ["uavs.5.name=x"])
    # setting the radian key replaces the file's degree key (the override wins)
    rad = load("paper-6.1a", ["uavs.0.attitude.systematic=[0.01, 0.01, 0.01]"]).config.uavs[0].attitude
    assert rad.systematic == (0.01, 0.01, 0.01)
    with pytest.raises(ScenarioError, match="from --runs"):
        load("paper-6.1a", ["monte_carlo.runs=0"], {"monte_carlo.runs": "--runs"})


def test_a_non_utf8_or_bom_file_is_one_line(tmp_path):
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + GOOD.encode())
    with pytest.raises(ScenarioError, match="byte-order mark"):
        load(str(bom))
    latin = tmp_path / "latin.toml"
    latin.write_bytes(GOOD.replace("6.1(a):", "6.1(a) \xe9:").encode("latin-1"))
    with pytest.raises(ScenarioError, match=r"not UTF-8 text \(byte 0xe9"):
        load(str(latin))


@pytest.mark.parametrize("name", sorted(shipped()))
def test_the_resolved_config_round_trips_to_the_same_fingerprint(name, tmp_path, capsys):
    assert main(["config", name, "--set", "monte_carlo.seed=7"]) == 0
    text = capsys.readouterr().out
    again = load(_write(tmp_path, text, "resolved.toml"))
    original = load(name, ["monte_carlo.seed=7"])
    assert again.fingerprint() == original.fingerprint() and again.config == original.config


def test_the_file_format_reference_in_the_docs_is_generated_from_the_models():
    text = DOCS.read_text()
    start, end = "<!-- reference: generated by `make docs` -->\n", "<!-- end of the generated reference -->"
    assert start in text and end in text
    assert text.split(start, 1)[1].split(end, 1)[0] == reference(EXPERIMENTS)


def test_list_prints_names_and_descriptions(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "paper-6.1a" in out and "6.1(d)" in out and "paper-6.2a" in out


@pytest.mark.figures
def test_run_writes_summary_table_figures_and_provenance(tmp_path, capsys):
    out = tmp_path / "o"
    argv = ["run", "paper-6.1a", "--runs", "2", "--out", str(out), "--quiet"]
    argv += ["--set", "time.duration=60", "--set", "metrics.transient_s=20"]
    assert main(argv) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["scenario"] == "paper-6.1a" and s["runs"] == 2 and s["seed"] == 2024
    for m in ("navigation", "corrected", "static"):
        assert set(s["metrics"][m]) >= {"rmse_pos_m", "rmse_pos_3d_m", "rmse_vel_mps", "rmse_pos_final_m"}
    p = s["provenance"]
    assert p["overrides"] == ["time.duration=60", "metrics.transient_s=20", "monte_carlo.runs=2"]
    assert p["config"]["time"]["duration"] == 60.0 and p["runs"] == 2 and p["seed"] == 2024
    assert (
        set(p["versions"]) >= {"cooptrack", "casadi", "numpy", "scipy"} and p["date"] and p["wall_time_s"] > 0
    )
    assert "commit" in p["git"]
    table = (out / "table.md").read_text()
    # the header shows what was actually run, not the file's description alone
    assert table.startswith("# paper-6.1a: 2 runs, seed 2024") and "`time.duration=60`" in table
    assert "60 s at dt = 1 s" in table and "final time t = 60 s" in table
    assert (out / "figures" / "rmse-UAV.png").stat().st_size > 10_000


@settings(max_examples=40, deadline=None)
@given(
    q=st.floats(1e-12, 1e3),
    rate=st.floats(-5.0, 5.0).filter(lambda x: abs(x) >= 1e-12),  # MIN_MAGNITUDE, in degrees
    horizon=st.integers(1, 200),
    sigma_deg=st.floats(1e-3, 10.0),
)
def test_any_valid_config_round_trips_through_its_toml_exactly(tmp_path_factory, q, rate, horizon, sigma_deg):
    sc = load(
        "tracking-6.2a",
        [
            f"filter.q={q!r}",
            f"target.turns.0.rate_deg={rate!r}",
            f"planner.horizon={horizon}",
            f"uavs.0.sensor.sigma_theta_deg={sigma_deg!r}",
        ],
    )
    path = tmp_path_factory.mktemp("rt") / "s.toml"
    path.write_text(to_toml(sc.config))
    assert load(str(path)).config == sc.config


#: the paper's section 6.2: the UAVs of each scenario and their attitude errors (deg)
SECTION_6_2 = {"paper-6.2a": (2, 0.1), "paper-6.2b": (2, 0.2), "paper-6.2c": (3, 0.2)}
STARTS = {"uav1": (16200.0, 11700.0), "uav2": (11700.0, 16200.0), "uav3": (13950.0, 13950.0)}


@pytest.mark.parametrize("name", sorted(SECTION_6_2))
def test_the_section_6_2_files_carry_the_papers_values(name):
    # 6.2(c) is 6.2(b) plus UAV3: "the other simulation parameters were consistent with those in 6.2(b)"
    cfg, (n, att) = load(name).config, SECTION_6_2[name]
    deg = math.radians
    assert [u.name for u in cfg.uavs] == ["uav1", "uav2", "uav3"][:n]
    for u in cfg.uavs:
        assert u.start == STARTS[u.name] and u.speed == 100.0 and u.rtk_std == (1.0, 1.0, 1.0)
        assert u.attitude.systematic == pytest.approx((deg(att),) * 3)
        assert u.attitude.random_std == pytest.approx((deg(att),) * 3)
        for s in (u.target_sensor, u.platform_sensor):
            assert (s.range_systematic, s.range_random_std) == (5.0, 5.0)
            assert s.angle_systematic == pytest.approx((deg(0.03),) * 2)
            assert s.angle_random_std == pytest.approx((deg(0.2),) * 2)
    assert (cfg.time.duration, cfg.time.dt, cfg.monte_carlo.runs) == (1500.0, 0.5, 200)
    assert [p.position for p in cfg.platforms] == [(0.0, 0.0, 0.0)]
    assert cfg.target.start == (95000.0, 95000.0) and cfg.target.velocity == (10.0, 10.0)
    turns = [x for w in cfg.target.turns for x in (w.start, w.end, w.rate)]
    assert turns == pytest.approx([350.0, 650.0, -deg(0.2), 850.0, 1150.0, deg(0.2)])  # right, left
    assert cfg.filter.mu0 == pytest.approx((0.3, 0.3, 0.4)) and cfg.filter.p_stay == (0.95,) * 3
    p = cfg.planner
    assert (p.horizon, p.uav.v0, p.uav.dv_max, p.uav.omega_max) == (9, 100.0, 10.0, 0.35)
    assert (p.uav.tau_v, p.uav.tau_omega, p.uav.altitude) == (0.5, 0.5, 2000.0)
