"""docs/scenarios.md's "How to add an experiment", followed literally: a minimal experiment module in a
temporary folder, registered in EXPERIMENTS, runs through ``cooptrack run``; and a results folder
written before a new option with a default that keeps the old behaviour resumes after it."""

import json
import textwrap

import pytest

from scenarios.cli import main
from scenarios.experiments import EXPERIMENTS

MODULE = '''
"""A toy experiment: white noise of a configured level."""
from pathlib import Path
from typing import Literal

import matplotlib.pyplot as plt
import numpy as np

from estimation.config import Config, PositiveFloat
from scenarios import plots
from scenarios.config import ScenarioConfig
from scenarios.tables import markdown_table


class Toy(Config):
    """The toy's table."""

    level: PositiveFloat = 1.0
    """Standard deviation of the noise."""
{extra}

class ToyScenario(ScenarioConfig):
    experiment: Literal["toy"]
    toy: Toy = Toy()
    """The toy."""


Config = ToyScenario
HEADLINE = {{"metrics.x.rms": ("x RMS", "rms")}}


def outputs(cfg):
    return {{"x2": (cfg.time.steps + 1,)}}


def run_once(cfg, seed):
    rng = np.random.default_rng(seed)
    gain = getattr(cfg.toy, "gain", 1.0)
    return {{"x2": (gain * cfg.toy.level * rng.standard_normal(cfg.time.steps + 1)) ** 2}}


def curves(cfg, results):
    return {{"x_rms": np.sqrt(np.mean([r["x2"] for r in results], axis=0))}}


def summarise(cfg, results):
    return {{"metrics": {{"x": {{"rms": float(np.sqrt(np.mean([r["x2"] for r in results])))}}}}}}


def table(summary):
    return markdown_table(("track", "RMS"), [("x", f"{{summary['metrics']['x']['rms']:.4f}}")])


def figures(cfg, summary, results, folder):
    fig, ax = plt.subplots()
    ax.plot(cfg.time.times, curves(cfg, results)["x_rms"])
    ax.set(xlabel="time (s)", ylabel="x RMS (-)")
    return [plots.save_figure(fig, Path(folder) / "x.png")]
'''

SCENARIO = """
name = "toy-1"
experiment = "toy"
[time]
duration = 5.0
dt = 0.5
[monte_carlo]
runs = 3
seed = 7
[metrics]
transient_s = 1.0
[toy]
level = 2.0
"""


def _install(tmp_path, monkeypatch, name, extra=""):
    (tmp_path / f"{name}.py").write_text(MODULE.format(extra=textwrap.indent(extra, "    ")))
    monkeypatch.syspath_prepend(str(tmp_path))
    module = __import__(name)
    monkeypatch.setitem(EXPERIMENTS, "toy", module)
    return module


@pytest.mark.figures
def test_an_experiment_added_as_the_guide_says_runs_and_survives_a_new_defaulted_option(
    tmp_path, monkeypatch, capsys
):
    _install(tmp_path, monkeypatch, "toy_v1")
    scenario = tmp_path / "toy-1.toml"
    scenario.write_text(SCENARIO)
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--quiet", "--out", str(out)]) == 0
    first = json.loads((out / "summary.json").read_text())
    assert first["runs"] == 3 and first["metrics"]["x"]["rms"] == pytest.approx(2.0, rel=0.3)
    assert (out / "figures" / "x.png").is_file() and (out / "curves.csv").is_file()
    # a new option whose default keeps the old behaviour: the folder resumes, nothing is recomputed
    _install(tmp_path, monkeypatch, "toy_v2", 'gain: PositiveFloat = 1.0\n"""A gain on the noise."""\n')
    assert main(["run", str(scenario), "--quiet", "--out", str(out)]) == 0
    again = json.loads((out / "summary.json").read_text())
    assert again["provenance"]["runs_resumed"] == 3 and again["metrics"] == first["metrics"]
    assert main(["plot", str(out)]) == 0  # and replots
    # another value of the option is another scenario: refused, naming the folder
    capsys.readouterr()
    assert main(["run", str(scenario), "--quiet", "--out", str(out), "--set", "toy.gain=2.0"]) == 2
    assert (
        "holds a run of a different configuration (toy.gain = its default there, 2.0 here)"
        in capsys.readouterr().err
    )


def test_the_fingerprint_holds_the_non_default_values_and_the_tags():
    from estimation.config import non_default
    from estimation.filters import CvFilter, ImmFilter
    from scenarios.scenario import load

    assert non_default(CvFilter()) == {"model": "cv"} and non_default(ImmFilter()) == {"model": "imm"}
    assert non_default(ImmFilter(q_ca=1e-4)) == {"model": "imm", "q_ca": 1e-4}
    a, b = load("paper-6.2a"), load("paper-6.2a", ['planner.solver="sqp"'])
    assert a.fingerprint() != b.fingerprint() and non_default(b.config)["planner"]["solver"] == "sqp"
    assert a.fingerprint() == load("paper-6.2a", ["monte_carlo.runs=7", 'name="other"']).fingerprint()
    # the same value written out or left to its default: the same scenario
    assert a.fingerprint() == load("paper-6.2a", ["filter.p_stay=[0.95, 0.95, 0.95]"]).fingerprint()
    uavs = non_default(a.config)["uavs"]
    assert len(uavs) == 2 and "name" in uavs[0]  # lists of tables compared item by item
