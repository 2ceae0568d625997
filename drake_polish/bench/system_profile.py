"""Where the closed loop's wall time goes, per system: a profile hook charging time to the
innermost LeafSystem on the Python stack (closed_loop_profile)."""

from __future__ import annotations

import inspect
import sys
import time


def _callback_owner_map(diagram) -> dict:
    """Source file of each Python LeafSystem class in the diagram -> a group name."""
    owners: dict[str, list[str]] = {}
    for system in diagram.GetSystems():
        cls = type(system)
        if cls.__module__.startswith("pydrake"):
            continue
        try:
            filename = inspect.getfile(cls)
        except TypeError:
            continue
        owners.setdefault(filename, [])
        label = f"{cls.__name__} ({system.get_name()})"
        if label not in owners[filename]:
            owners[filename].append(label)
    return {f: ", ".join(v) for f, v in owners.items()}


CPP = "C++ (plant step, hydroelastic contact, solver, framework)"


OTHER = "other Python callbacks"


def profile_systems(diagram, simulator, seconds: float) -> dict:
    """Share of wall time per system over the next `seconds` simulated seconds.

    A profile hook (sys.setprofile) keeps the innermost LeafSystem on the Python stack:
    each Python function defined in a system's source file makes that system current
    until it returns; helpers it calls (numpy, pydrake bindings, the wrench and quaternion
    modules) stay charged to it, and so does the C++ they run (the plant's kinematics and
    Jacobians a controller evaluates). A system evaluated through another's input port
    (the DMP's outputs pulled by the controller) is charged to itself, not to the caller.
    Time with no Python system on the stack is C++ in AdvanceTo: the discrete plant step,
    hydroelastic contact, the solver, the framework. The hook adds a little to every
    Python call, so the Python shares are upper bounds.
    """
    owners = _callback_owner_map(diagram)
    by_code: dict = {}
    totals: dict[str, float] = {}
    entries: dict[str, int] = {}
    stack: list[str] = []
    state = {"current": CPP, "last": 0.0}
    clock = time.perf_counter

    def hook(frame, event, _arg):
        if event == "call":
            now = clock()
            current = state["current"]
            totals[current] = totals.get(current, 0.0) + now - state["last"]
            state["last"] = now
            code = frame.f_code
            name = by_code.get(code, False)
            if name is False:
                name = by_code[code] = owners.get(code.co_filename)
            stack.append(current)
            if name is not None and name != current:
                state["current"] = name
                entries[name] = entries.get(name, 0) + 1
            elif name is None and current == CPP:
                state["current"] = OTHER
        elif event == "return":
            now = clock()
            current = state["current"]
            totals[current] = totals.get(current, 0.0) + now - state["last"]
            state["last"] = now
            state["current"] = stack.pop() if stack else CPP

    t0 = simulator.get_context().get_time()
    start = clock()
    state["last"] = start
    sys.setprofile(hook)
    try:
        simulator.AdvanceTo(t0 + seconds)
    finally:
        sys.setprofile(None)
    end = clock()
    current = state["current"]
    totals[current] = totals.get(current, 0.0) + end - state["last"]
    wall = end - start
    shares = {
        k: {"share": v / wall, "s_per_sim_s": v / seconds, "entries_per_sim_s": entries.get(k, 0) / seconds}
        for k, v in sorted(totals.items(), key=lambda kv: -kv[1])
    }
    return {
        "profiled_sim_s": seconds,
        "profiled_wall_s": wall,
        "method": "sys.setprofile: time charged to the innermost LeafSystem on the Python stack "
        "(its helpers and the C++ it calls included); the rest is C++ in AdvanceTo",
        "systems": shares,
    }
