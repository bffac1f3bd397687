"""``companion bench sim``: its tables, and the CPU time by stage it splits a run into."""

from __future__ import annotations

import json

from companion.bench import sim_bench


def test_the_bench_splits_a_run_by_stage_against_the_budget(tmp_path, capsys) -> None:
    out = tmp_path / "sim.json"
    result = sim_bench.main(["hallway"], ["16x256"], 2.0, out, target_speedup=20.0)
    printed = capsys.readouterr().out
    assert "50 ms" in printed  # 20x real time: 50 ms per simulated second
    assert "sim floor" in printed
    (row,) = json.loads(out.read_text())["rows"]
    assert row == result["rows"][0]
    stages = row["cpu_ms_per_simulated_s"]
    assert set(stages) == set(sim_bench.STAGES)
    assert all(stages[s] > 0.0 for s in sim_bench.STAGES)
    # The stages share out the process's CPU time, nothing counted twice: together no more
    # than the wall time the run took (one thread does nearly all of it; the flight log's
    # writer thread may run beside it, hence the allowance).
    total = sum(stages.values())
    assert total <= row["ms_per_simulated_s"] * 1.5
    assert result["target_speedup"] == 20.0
