"""Drake's warning about rigid half spaces and deformable contact is silenced where the
station is built (the station has no deformable body), and only that message."""

from __future__ import annotations

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import logging
    from pydrake.systems.framework import DiagramBuilder
    from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
    from drake_polish.sim.station import HALF_SPACE_DEFORMABLE_WARNING, add_station

    scenario = load_scenario(filename=NOMINAL_SCENARIO)
    assert scenario.workpiece.use_half_space
    builder = DiagramBuilder()
    add_station(builder, scenario)
    builder.Build().CreateDefaultContext()  # where Drake emits the warning
    drake = logging.getLogger("drake")
    drake.warning(HALF_SPACE_DEFORMABLE_WARNING)  # the same message again: dropped
    drake.warning("another Drake warning")  # any other message: passes
""")


def test_half_space_warning_silenced_and_others_pass():
    proc = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "half spaces are not currently supported" not in proc.stderr
    assert "another Drake warning" in proc.stderr


def test_without_the_station_drake_still_warns():
    """The same logging set-up shows the message when no station installed the filter."""
    script = (
        "import logging, pydrake.all\n"
        "from drake_polish.sim.station import HALF_SPACE_DEFORMABLE_WARNING\n"
        "logging.getLogger('drake').warning(HALF_SPACE_DEFORMABLE_WARNING)\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "half spaces are not currently supported" in proc.stderr
