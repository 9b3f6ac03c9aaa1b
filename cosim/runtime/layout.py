"""The Foxglove layout for reviewing a run, shipped as ``cosim/layouts/albedo-cosim-review.json``
and written by ``albedo-cosim layout --out FILE.json``.

Panels (for the built-in scenarios' instance names: orbit, truth, css, ar, filter):

- a 3D panel that follows the truth body frame ``B`` (camera locked to it), showing the frames
  ``B`` and ``B_est`` of ``/tf`` and the review scene ``/scene`` (sun, field and albedo arrows,
  true and estimated; the photodiodes' fields of view);
- three plots of the attitude error about the x, y and z axes of B against the filter's own
  plus and minus 3 sigma (``/filter/attitude_error``);
- the 24 photodiode currents (``/css.I``);
- the albedo vector in B, true (``/css.albedo_B``) and estimated (``/ar.albedo_est_B``);
- the filter's outputs as raw messages.

:func:`review_layout` builds the layout; the shipped file is its JSON (a test holds them equal).
"""

import json
from pathlib import Path

LAYOUT_FILE = Path(__file__).resolve().parents[1] / "layouts" / "albedo-cosim-review.json"

AXES = "xyz"
PHOTODIODES = 24


def _plot(title, paths):
    return {"title": title, "paths": [{"value": p, "enabled": True, "timestampMethod": "receiveTime",
                                       "label": label} for p, label in paths],
            "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True,
            "legendDisplay": "floating", "showPlotValuesInLegend": False, "isSynced": True,
            "xAxisVal": "timestamp", "sidebarDimension": 240}


def review_layout(filter_topic="/filter/attitude_error", css="css", ar="ar", estimate="filter"):
    """The layout as a dict (Foxglove's layout file: configById, layout, ...)."""
    three_d = {
        "cameraState": {"perspective": True, "distance": 3.5, "phi": 55, "thetaOffset": 35,
                        "fovy": 45, "near": 0.01, "far": 1000, "target": [0, 0, 0],
                        "targetOffset": [0, 0, 0], "targetOrientation": [0, 0, 0, 1]},
        "followMode": "follow-pose", "followTf": "B",
        "scene": {"transforms": {"showLabel": True, "axisScale": 1.3, "labelSize": 0.12},
                  "labelScaleFactor": 1},
        "transforms": {"frame:B": {"visible": True}, "frame:B_est": {"visible": True},
                       "frame:N": {"visible": False}},
        "topics": {"/scene": {"visible": True}},
        "layers": {"grid": {"layerId": "foxglove.Grid", "instanceId": "grid", "label": "Grid",
                            "visible": False, "frameLocked": True, "size": 4, "divisions": 8,
                            "lineWidth": 1, "color": "#248eff", "position": [0, 0, 0],
                            "rotation": [0, 0, 0]}},
        "publish": {"type": "point", "poseTopic": "", "pointTopic": "", "poseEstimateTopic": ""},
        "imageMode": {}}
    config = {"3D!review": three_d}
    for i, axis in enumerate(AXES):
        config[f"Plot!error_{axis}"] = _plot(
            f"attitude error about {axis}_B and the filter's 3 sigma [deg]",
            [(f"{filter_topic}.error_deg[{i}]", f"error {axis}"),
             (f"{filter_topic}.plus_3sigma_deg[{i}]", "+3 sigma"),
             (f"{filter_topic}.minus_3sigma_deg[{i}]", "-3 sigma")])
    config["Plot!currents"] = _plot("photodiode currents [A]", [
        (f"/{css}.I[{k}]", f"I[{k + 1}]") for k in range(PHOTODIODES)])
    config["Plot!albedo"] = _plot("albedo vector in B, true and estimated [A]", [
        (f"/{css}.albedo_B[{i}]", f"true {axis}") for i, axis in enumerate(AXES)] + [
        (f"/{ar}.albedo_est_B[{i}]", f"estimated {axis}") for i, axis in enumerate(AXES)])
    config["RawMessages!filter"] = {"topicPath": f"/{estimate}", "diffEnabled": False,
                                    "diffMethod": "custom", "diffTopicPath": "",
                                    "showFullMessageForDiff": False}
    errors = {"first": "Plot!error_x", "second": {"first": "Plot!error_y",
                                                 "second": "Plot!error_z", "direction": "column"},
              "direction": "column", "splitPercentage": 33.3}
    signals = {"first": "Plot!currents", "second": {"first": "Plot!albedo",
                                                   "second": "RawMessages!filter",
                                                   "direction": "column", "splitPercentage": 60},
               "direction": "column", "splitPercentage": 45}
    return {"configById": config, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1},
            "layout": {"first": "3D!review",
                       "second": {"first": errors, "second": signals, "direction": "row",
                                  "splitPercentage": 50},
                       "direction": "row", "splitPercentage": 45}}


def layout_text():
    """The JSON text of :func:`review_layout`, as shipped."""
    return json.dumps(review_layout(), indent=2) + "\n"


def message_paths(layout):
    """Every message path the layout's plots and panels read (topic.field[i] strings), and the
    3D panel's topics."""
    out = []
    for key, panel in layout["configById"].items():
        out += [p["value"] for p in panel.get("paths", [])]
        if "topicPath" in panel:
            out.append(panel["topicPath"])
        out += list(panel.get("topics", {}))
    return out


def write_layout(out):
    """Write the shipped layout through the OutputFile ``out``; returns where it is."""
    data = LAYOUT_FILE.read_bytes()
    with out:
        out.open()
        with out.file() as f:
            f.write(data)
        return out.commit()


__all__ = ["LAYOUT_FILE", "review_layout", "layout_text", "message_paths", "write_layout"]
