"""analysis/results_md.py's curved section: written into an existing page in place (the
other sections kept byte for byte), replaced on a rerun, refused without a page."""

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "analysis" / "results_md.py"
PASS = {
    "robot": "ur16e",
    "part": "curved_convex",
    "duration_s": 25.0,
    "demonstrator_force_rmse_n": 0.025,
    "force_rmse_n": 0.088,
    "force_rmse_first_half_n": 0.074,
    "contact_lost_s": 0.0,
    "tool_to_normal_max_deg": 0.16,
    "normal_turn_max_deg": 17.4,
    "removal_volume_m3": 2.0e-12,
    "removal_preston_integral_m3": 2.0e-12,
    "real_time_factor": 1.0,
}


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def test_the_curved_section_goes_into_the_page_in_place(tmp_path):
    passes = tmp_path / "passes.json"
    passes.write_text(json.dumps({"passes": [PASS]}))
    page = tmp_path / "results.md"
    before, after = "# Measured results\n\n## The reproduction\n\nkept\n", "## Learning in the loop\n\nalso kept\n"
    page.write_text(before + "\n## Curved workpieces\n\nold numbers\n\n" + after)
    assert _run("--curved-passes", passes, "--out", page).returncode == 0
    text = page.read_text()
    assert text.startswith(before) and text.endswith(after)
    assert (
        "old numbers" not in text and "| ur16e | curved_convex | 17.4 | 0.025 | 0.088 (0.074) | 0.16 | 1.0000 |" in text
    )
    passes.write_text(json.dumps({"passes": [dict(PASS, force_rmse_n=0.09)]}))
    assert _run("--curved-passes", passes, "--out", page).returncode == 0
    again = page.read_text()
    assert again.count("## Curved workpieces") == 1 and "| 0.090 (0.074) |" in again and again.endswith(after)


def test_without_a_page_to_update_it_is_one_error_line(tmp_path):
    passes = tmp_path / "passes.json"
    passes.write_text(json.dumps({"passes": [PASS]}))
    r = _run("--curved-passes", passes, "--out", tmp_path / "missing.md")
    assert r.returncode == 2 and "missing.md" in r.stderr and len(r.stderr.strip().splitlines()) == 1
