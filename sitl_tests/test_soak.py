"""``companion bench soak`` as a user runs it, briefly: the app flown with garbage thrown at
it, memory and descriptors sampled (the long run is docs/performance.md's figure)."""

from __future__ import annotations

import json
import subprocess
import sys


def test_a_short_soak_flies_and_holds_no_more_descriptors(tmp_path):
    out = tmp_path / "soak.json"
    done = subprocess.run(
        [sys.executable, "-m", "companion.cli", "bench", "soak", "--minutes", "0.6",
         "--sample-s", "4", "--garbage-every-s", "3", "--max-growth", "0.5", "--json", str(out)],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert "bounded; flying in" in done.stdout
    result = json.loads(out.read_text())
    samples = result["samples"]
    assert len(samples) >= 8
    assert result["recovered"]
    assert samples[-1]["state"] == "flying"
    assert samples[-1]["child_rss_mb"] > 50  # the perception process itself, mapping
    assert samples[-1]["app_fds"] <= samples[len(samples) // 2]["app_fds"] + 4
    assert samples[-1]["child_fds"] <= samples[len(samples) // 2]["child_fds"] + 4
