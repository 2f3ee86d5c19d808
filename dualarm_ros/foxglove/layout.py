"""The Foxglove layout of a scenario: ``config/foxglove/dualarm.json`` is the paper's.

``python -m dualarm_ros.foxglove.layout [--scenario NAME|PATH] [-o DIR]`` writes
``DIR/dualarm.json`` (default: the paper scenario, ``out/foxglove``); ``run_all --foxglove``
writes the running scenario's next to its summary (``foxglove_layout.json``). The shipped
file is the paper scenario's, and ``tests/test_foxglove.py`` checks it is what this module
builds.

The layout is the format the Foxglove app and Lichtblick import (Layouts, Import from
file): ``configById`` (each panel's settings, keyed ``Type!id``) and ``layout``, the tree
of splits. Panels: the 3D scene (``/viz/markers`` in frame ``world``, seen from above:
the arms move in the x-y plane), the tracking error ``e = x - x_d``, the internal-force
error ``F_I - F_Id`` of each arm, the commanded joint torques, the diagnostics and the
parameters panel. A plot picks a ``/controller/state`` entry by its index in
``position``; the index is that of its label in ``name``
(:func:`dualarm_sim.names.controller_state_names`), so each series carries
the entry's name as its label; the number of arms decides the indices.

The 3D view is orthographic, from above, centred on the cell: its height is the box
:func:`dualarm_sim.drawing.scene.extent` gives for the scenario (every arm, along the whole
reference path), or that box's width over :data:`PANEL_ASPECT` if that is more, so the
whole cell is in view in a window of 1400x900 or larger, the app's left sidebar open or
not. The parameters panel beside it is wide enough for names and values, and tall enough
for the controller's gains, which the bridge sends first (:mod:`.parameters`).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from dualarm_sim.cli import add_output, command, output_dir, parser, wrote

STATE = "/controller/state"
#: Width over height of the 3D panel's view in a 1400x900 window with the app's left sidebar
#: open, the narrower case (Lichtblick: about 600x460 pixels; 770x460 with it closed).
PANEL_ASPECT = 1.2
SCENE = "/viz/markers"
DIAGNOSTICS = "/diagnostics"
#: What ``run_all --foxglove`` names the running scenario's layout in its output directory.
LAYOUT_FILE = "foxglove_layout.json"


def _series(names: list[str], wanted: list[str], units: str) -> list[dict]:
    return [{"value": f"{STATE}.position[{names.index(n)}]", "enabled": True, "label": f"{n} ({units})",
             "timestampMethod": "receiveTime"} for n in wanted]


def _plot(title: str, paths: list[dict]) -> dict:
    return {"title": title, "paths": paths, "showXAxisLabels": True, "showYAxisLabels": True,
            "showLegend": True, "legendDisplay": "floating", "showPlotValuesInLegend": False,
            "isSynced": True, "xAxisVal": "timestamp", "followingViewWidth": 10, "sidebarDimension": 240}


def camera(sc) -> dict:
    """The 3D panel's camera for scenario ``sc``: orthographic, from above (``phi`` 0, x to
    the right, y up), centred on the cell, ``distance`` (the view's height, m) holding all
    of it (:func:`dualarm_sim.drawing.scene.extent`) in a panel of :data:`PANEL_ASPECT`.

    >>> from dualarm_sim.params.scenario import load_scenario
    >>> c = camera(load_scenario("three_arms"))
    >>> c["targetOffset"], c["distance"]
    ([0.786, 0.1, 0.0], 2.844)
    """
    from dualarm_sim.drawing.scene import extent

    lo, hi = extent(sc)
    centre = (lo + hi) / 2
    width, height = hi - lo
    distance = max(float(height), float(width) / PANEL_ASPECT)
    return {"perspective": False, "distance": round(distance, 3), "phi": 0.0, "thetaOffset": 0.0,
            "targetOffset": [round(float(centre[0]), 3), round(float(centre[1]), 3), 0.0], "target": [0, 0, 0],
            "targetOrientation": [0, 0, 0, 1], "fovy": 45, "near": 0.01, "far": 100}


def _scene(sc) -> dict:
    cam = camera(sc)
    # A grid of 0.1 m cells under the whole view, whole metres on a side.
    size = int(math.ceil(cam["distance"] * max(PANEL_ASPECT, 1.0))) + 1
    centre = [round(v, 1) for v in cam["targetOffset"][:2]] + [0]
    return {"followTf": "world", "followMode": "follow-none",
            "topics": {SCENE: {"visible": True}},
            "cameraState": cam,
            "layers": {"grid": {"layerId": "foxglove.Grid", "visible": True, "frameId": "world", "size": size,
                                "divisions": 10 * size, "lineWidth": 1, "color": "#248eff66", "position": centre,
                                "rotation": [0, 0, 0], "order": 1}},
            "scene": {"enableStats": False, "transforms": {"showLabel": False}}}


def topics() -> list[str]:
    """The topics the layout's panels show (the scene, the plots' ``/controller/state``, the
    diagnostics): what the Foxglove app subscribes to with this layout open."""
    return [SCENE, STATE, DIAGNOSTICS]


def layout(sc) -> dict:
    """The layout for scenario ``sc`` (its arms decide the plots' indices and the 3D view)."""
    from dualarm_sim.names import controller_state_names, e_FI_names, tau_names

    k = sc.k
    names = controller_state_names(k)
    config = {
        "3D!scene": _scene(sc),
        "Plot!tracking": _plot("tracking error e = x - x_d (m)", _series(names, ["e_x", "e_y"], "m")),
        "Plot!internal_force": _plot("internal-force error F_I - F_Id (N)", _series(
            names, e_FI_names(k), "N")),
        "Plot!torques": _plot("commanded joint torques (N*m)", _series(
            names, tau_names(k), "N*m")),
        "DiagnosticSummary!diagnostics": {"topicToRender": DIAGNOSTICS, "pinnedIds": [],
                                          "hardwareIdFilter": "", "sortByLevel": True},
        "Parameters!parameters": {"title": "Parameters"},
    }
    # Above: the 3D scene and the parameters (55 : 45); below, side by side: the three plots
    # and the diagnostics (a quarter each); 60 : 40 of the height.
    quarter = {"direction": "row", "splitPercentage": 50, "first": "Plot!torques",
               "second": "DiagnosticSummary!diagnostics"}
    tree = {"direction": "column", "splitPercentage": 60,
            "first": {"direction": "row", "splitPercentage": 55, "first": "3D!scene",
                      "second": "Parameters!parameters"},
            "second": {"direction": "row", "splitPercentage": 25, "first": "Plot!tracking",
                       "second": {"direction": "row", "splitPercentage": 100 / 3, "first": "Plot!internal_force",
                                  "second": quarter}}}
    return {"configById": config, "globalVariables": {}, "userNodes": {}, "linkedGlobalVariables": [],
            "playbackConfig": {"speed": 1}, "layout": tree}


def text(sc) -> str:
    """The layout as the file holds it (sorted keys, two-space indent, final newline)."""
    return json.dumps(layout(sc), indent=2, sort_keys=True) + "\n"


def shipped_path() -> Path:
    """The installed ``dualarm_config/foxglove/dualarm.json`` (the paper scenario's layout)."""
    from importlib.resources import files

    return Path(str(files("dualarm_config") / "foxglove" / "dualarm.json"))


@command
def main(argv=None) -> int:
    from dualarm_sim.cli import add_scenario
    from dualarm_sim.errors import ParameterError
    from dualarm_sim.params.scenario import load_scenario

    ap = parser("python -m dualarm_ros.foxglove.layout", "Write the Foxglove layout of a scenario.",
                ["python -m dualarm_ros.foxglove.layout          # out/foxglove/<date>_<time>/dualarm.json",
                 "python -m dualarm_ros.foxglove.layout --scenario three_arms -o out/three"])
    add_scenario(ap)
    add_output(ap, "foxglove")
    args = ap.parse_args(argv)
    try:
        sc = load_scenario(args.scenario)
    except ParameterError as err:
        ap.error(str(err))
    output_dir(ap, args)
    (args.output / "dualarm.json").write_text(text(sc))
    print(wrote("foxglove.layout", args.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
