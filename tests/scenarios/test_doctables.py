"""The docs' measured tables equal the JSON files they were rendered from (scenarios.doctables), and
the check catches an edited number, a missing JSON and an unknown kind."""

import shutil
from pathlib import Path

from scenarios import doctables

DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_every_marked_table_in_the_docs_equals_its_json():
    assert doctables.check([DOCS]) == []
    assert any(doctables.tables(p) for p in DOCS.glob("*.md"))  # the check has something to check


def _copy(tmp_path) -> Path:
    (tmp_path / "data").mkdir()
    shutil.copy(DOCS / "data" / "bench_closed_loop.json", tmp_path / "data")
    page = tmp_path / "page.md"
    table = doctables.render("closed-loop-stages", DOCS / "data" / "bench_closed_loop.json")
    page.write_text(
        f"Text.\n\n<!-- table: closed-loop-stages data/bench_closed_loop.json -->\n{table}\n\nMore.\n"
    )
    return page


def test_an_edited_number_a_missing_json_and_an_unknown_kind_fail_the_check(tmp_path):
    page = _copy(tmp_path)
    assert doctables.check([page]) == []
    page.write_text(page.read_text().replace("| 6.53 |", "| 6.35 |"))
    (problem,) = doctables.check([page])
    assert "the closed-loop-stages table differs from bench_closed_loop.json" in problem and "6.35" in problem
    assert doctables.write([page]) == [page] and doctables.check([page]) == []  # rewritten from the JSON
    assert "Text.\n" in page.read_text() and page.read_text().endswith("More.\n")
    page.write_text(page.read_text().replace("data/bench_closed_loop.json", "data/gone.json"))
    assert "gone.json" in doctables.check([page])[0]
    page.write_text(page.read_text().replace("closed-loop-stages data/gone", "stages data/gone"))
    assert "unknown table kind 'stages'" in doctables.check([page])[0]


def test_the_benchmark_tables_show_each_rows_numbers_and_its_budget_stops():
    row = {
        "solver": "gradient",
        "setting": "published",
        "median_ms": 106.84,
        "p95_ms": 207.1,
        "iterations_median": 4000.0,
        "failures": 0,
        "stopped_by_budget": 17,
        "safety_limit_hits": 2,
        "share_median": 0.0981,
        "share_p10": -0.0004,
        "share_shift_median": -91.94,
        "share_shift_p10": float("nan"),
        "share_median_by_window": {"start": 0.0, "spreading": 0.18149},
    }
    ipopt = {**row, "solver": "ipopt", "setting": "default", "stopped_by_budget": 0, "safety_limit_hits": 0}
    first = {"published | start": [2.1e-10, 4.4e-9], "published | spreading": [0.0012, 0.0003]}
    data = {"rows": [ipopt, row], "first_steps": first}
    table = doctables.render_data("bench-nmpc", data).splitlines()
    assert table[0].startswith("| solver | setting | median ms |") and table[1].startswith("|---|---|---:|")
    assert table[2].startswith("| ipopt | – | 106.8 | 207.1 | 4000 | 0 | 0 | 9.8 % |")
    assert table[3] == (
        "| gradient | published | 106.8 | 207.1 | 4000 | 0 | 17 + 2 safety "
        "| 9.8 % | -0.0 % | -9194.0 % | n/a |"
    )
    windows = doctables.render_data("bench-nmpc-windows", data).splitlines()
    assert windows[0] == "| solver | setting | start | spreading |"
    assert windows[3] == "| gradient | published | 0.0 % | 18.1 % |"
    steps = doctables.render_data("bench-nmpc-first-steps", data).splitlines()
    assert steps[0] == "| setting | start | spreading |"
    assert steps[2] == "| published | 2e-10 / 4e-09 | 0.001 / 0.0003 |"


def test_the_bias_table_labels_its_rows_by_folder_name_and_shows_the_turns_only_where_they_differ():
    def row(name, ratio):
        return {
            "name": name, "ratio": ratio, "rmse": 12.44, "straights": [2.13, 2.86], "turns": 4.56,
            "inside": 0.5449, "pos_vel": [2.52, 0.71], "corrected": [69.2, 88.4],
            "corrected_nees": [4.1, 3.2], "navigation": [255.4, 269.1], "fallbacks": 274,
        }  # fmt: skip

    ref = row("paper-6.2a-prediction-fixed-white", None)
    rows = [ref, row("paper-6.2a-prediction-fixed-consider", (1.0104, 1.004, 1.0151)), row("x", None)]
    data = {"groups": [{"rows": rows}]}
    table = doctables.render_data("bias-fusion", data).splitlines()
    assert table[0].startswith("| scenario | offsets | filter | noise at | fused RMSE (m) | vs reference |")
    assert table[2] == (
        "| 6.2(a) | fixed | `white` | prediction | 12.4 | — | 2.1 / 2.9 | 4.6 | 0.54 | 2.5 / 0.7 "
        "| 69 / 88 | 4 / 3 | 255 / 269 | 274 |"
    )
    assert "| 12.4 | +1 % [+0, +2] |" in table[3]
    assert table[4].startswith("| x |   |   |   | 12.4 |")  # any other folder by its name
    data["groups"].append({"rows": [row("paper-6.2b-prediction-drawn-consider-rate", None)]})
    data["groups"][-1]["rows"].append(row("paper-6.2c-prediction-fixed-consider-fused-rate", None))
    table = doctables.render_data("bias-fusion", data).splitlines()
    assert "| noise at | turns | fused RMSE (m) |" in table[0] and len(table) == 7
    assert table[2].startswith("| 6.2(a) | fixed | `white` | prediction | axis | 12.4 |")
    assert table[4].startswith("| x |   |   |   |   | 12.4 |")
    assert table[5].startswith("| 6.2(b) | drawn | `consider` | prediction | rate | 12.4 |")
    assert table[6].startswith("| 6.2(c) | fixed | `consider` | prediction | fused rate | 12.4 |")


def test_the_commands_table_shows_each_weights_numbers_and_no_change_for_the_reference():
    def row(weight, before, after):
        return {
            "rate_weight": weight, "rmse_pos_m": 11.1949, "rmse_ci": [10.93, 11.454],
            "rmse_vel_mps": 0.4579, "rmse_vel_ci": [0.4528, 0.4631],
            "change_before_pct": before, "change_after_pct": after, "nees": 18.63,
            "variation_speed": 0.00041, "variation_turn": 0.00136, "fallbacks": 0, "steps": 60000,
            "solve_ms_median": 0.8812, "solve_ms_p95": 5.349, "iterations_median": 2.0,
            "range_after_km": 126.6,
        }  # fmt: skip

    data = {
        "rows": [
            row(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
            row(0.01, (0.0, -0.01, 0.02), (-24.76, -26.47, -23.1)),
        ]
    }
    table = doctables.render_data("commands-study", data).splitlines()
    assert table[0].startswith("| rate_weight | fused RMSE (m) | change before 90° | change after 90° |")
    assert table[2].startswith("| 0 | 11.19 [10.93, 11.45] | — | — | 0.458 [0.453, 0.463] | 18.6 |")
    assert table[3] == (
        "| 0.01 | 11.19 [10.93, 11.45] | +0.0 % [-0.0, +0.0] | -24.8 % [-26.5, -23.1] "
        "| 0.458 [0.453, 0.463] | 18.6 | 0.0004 "
        "| 0.0014 | 0 of 60000 | 0.88 / 5.35 | 2 | 127 |"
    )
