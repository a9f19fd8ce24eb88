"""The kinematics report's tables: per-frame, beats and bouts CSVs, the summary (JSON, CSV)."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import write_text_atomic
from .kindata import Kinematics

__all__ = ["per_frame_table", "write_tables"]


def _csv_text(header: list[str], rows: np.ndarray | list[list[Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow(["" if isinstance(v, float) and not math.isfinite(v) else v for v in r])
    return buf.getvalue()


def _g(v: Any) -> Any:
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    v = float(v)
    return float(f"{v:.6g}") if math.isfinite(v) else v


def per_frame_table(kin: Kinematics) -> tuple[list[str], list[list[Any]]]:
    """The per-frame CSV's header and rows (units in the column names)."""
    u = kin.unit
    n_seg = kin.segment_angle.shape[1]
    n_int = kin.curvature.shape[1]
    P = kin.lateral.shape[1]
    bout = np.full(len(kin.frame), "", dtype=object)
    for b in kin.bouts:
        bout[(kin.time >= b["start"] - 1e-9) & (kin.time < b["end"] - 1e-9)] = b["kind"]
    header = [
        "frame", "time_s", "valid", "interpolated", "confidence", f"x_{u}", f"y_{u}",
        f"speed_{u}_per_s", f"path_speed_{u}_per_s", f"acceleration_{u}_per_s2", "heading_deg",
        "turning_rate_deg_per_s", "tail_angle_deg", f"tail_lateral_{u}", "fin_angle_left_deg",
        "fin_angle_right_deg", "bout",
        *[f"segment_angle_{i}_deg" for i in range(n_seg)],
        *[f"curvature_{i + 1}_per_{u}" for i in range(n_int)],
        *[f"lateral_{i}_{u}" for i in range(P)],
    ]  # fmt: skip
    rows = []
    for i in range(len(kin.frame)):
        rows.append(
            [
                int(kin.frame[i]), _g(kin.time[i]), int(kin.valid[i]), int(kin.interpolated[i]),
                _g(kin.confidence[i]), _g(kin.position[i, 0]), _g(kin.position[i, 1]),
                _g(kin.speed[i]), _g(kin.path_speed[i]), _g(kin.acceleration[i]), _g(kin.heading[i]),
                _g(kin.turning_rate[i]), _g(kin.tail_angle[i]), _g(kin.lateral[i, -1]),
                _g(kin.fin_angle[i, 0]), _g(kin.fin_angle[i, 1]),
                bout[i],
                *[_g(v) for v in kin.segment_angle[i]],
                *[_g(v) for v in kin.curvature[i]],
                *[_g(v) for v in kin.lateral[i]],
            ]
        )  # fmt: skip
    return header, rows


def write_tables(kin: Kinematics, outdir: str | os.PathLike[str]) -> dict[str, Path]:
    """Write ``per_frame.csv``, ``beats.csv``, ``bouts.csv``, ``summary.json`` and
    ``summary.csv`` into ``outdir`` (created), each atomically. Returns their paths."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    u = kin.unit
    paths: dict[str, Path] = {}
    header, rows = per_frame_table(kin)
    paths["per_frame"] = out / "per_frame.csv"
    write_text_atomic(paths["per_frame"], _csv_text(header, rows))
    b = kin.beats
    P = kin.lateral.shape[1]
    bh = ["beat", "start_s", "end_s", "frequency_hz", "side", "tail_angle_amplitude_deg",
          f"tail_amplitude_{u}", "tail_amplitude_bl", *[f"amplitude_{i}_{u}" for i in range(P)]]  # fmt: skip
    brows = [
        [j, _g(b["start"][j]), _g(b["end"][j]), _g(b["frequency"][j]),
         "left" if b["side"][j] > 0 else "right", _g(b["tail_angle_amplitude"][j]),
         _g(b["tail_amplitude"][j]), _g(b["tail_amplitude"][j] / kin.body_length),
         *[_g(v) for v in b["body_amplitude"][j]]]
        for j in range(kin.n_beats)
    ]  # fmt: skip
    paths["beats"] = out / "beats.csv"
    write_text_atomic(paths["beats"], _csv_text(bh, brows))
    paths["bouts"] = out / "bouts.csv"
    write_text_atomic(
        paths["bouts"],
        _csv_text(
            ["bout", "kind", "start_s", "end_s", "duration_s"],
            [
                [j, x["kind"], _g(x["start"]), _g(x["end"]), _g(x["end"] - x["start"])]
                for j, x in enumerate(kin.bouts)
            ],
        ),
    )
    s = kin.summary()
    s["arc_fraction"] = [_g(v) for v in kin.arc]
    s["params"] = {k: getattr(kin.params, k) for k in kin.params.__dataclass_fields__}
    paths["summary_json"] = out / "summary.json"
    write_text_atomic(paths["summary_json"], json.dumps(s, indent=1) + "\n")
    flat = {k: v for k, v in s.items() if not isinstance(v, (list, dict))}
    paths["summary_csv"] = out / "summary.csv"
    write_text_atomic(
        paths["summary_csv"], _csv_text(list(flat), [[("" if v is None else v) for v in flat.values()]])
    )
    return paths
