"""The result of one evaluation and its plain-text table (``salt eval``, ``salt report``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["CLASS_COLUMNS", "CLASS_HEADERS", "EFFORT_COLUMNS", "SUMMARY_COLUMNS", "EvalResult", "effort_cells",
           "format_result"]


@dataclass
class EvalResult:
    """All metrics of one sequence, in percent, plus the bookkeeping that explains them."""

    summary: dict[str, float | None]
    per_class: list[dict[str, Any]]
    info: dict[str, Any]
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"units": "percent", "summary": self.summary, "per_class": self.per_class,
                "info": self.info, "notes": self.notes}

    def format_table(self) -> str:
        """A readable plain-text table: summary line, per-class table, protocol notes."""
        return format_result(self.to_dict())


SUMMARY_COLUMNS = ("PQ", "RQ", "SQ", "PQ_th", "PQ_st", "mIoU", "LSTQ", "S_assoc", "S_cls")
CLASS_COLUMNS = ("PQ", "RQ", "SQ", "IoU", "S_assoc", "TP", "FP", "FN", "gt_points", "to_fix_pct")
#: column headers where they differ from the key
CLASS_HEADERS = {"to_fix_pct": "to fix %"}
#: annotator-effort figures: (header, "summary" or "info", key); counts except the percentages
EFFORT_COLUMNS = (
    ("clicks", "summary", "clicks"),
    ("to fix %", "summary", "points_to_fix"),
    ("in ground", "info", "points_to_fix_in_ground_pct"),
    ("in objects", "info", "points_to_fix_in_objects_pct"),
    ("unlabelled", "info", "points_to_fix_unlabelled_pct"),
    ("split", "summary", "things_split"),
    ("split %", "info", "things_split_pct"),
    ("instances", "info", "gt_thing_instances"),
)


def effort_cells(result: dict[str, Any]) -> list[tuple[str, Any]]:
    """(header, value) of the annotator-effort figures present in a result dict (old eval.json: none;
    the ground / objects split only where the caller knew which segments are ground)."""
    if "clicks" not in result["summary"]:
        return []
    return [(header, result[where].get(key)) for header, where, key in EFFORT_COLUMNS
            if key in result[where] or where == "summary"]


def _cell(value: Any, width: int) -> str:
    if value is None:
        return "-".rjust(width)
    if isinstance(value, float):
        return f"{value:.1f}".rjust(width)
    return str(value).rjust(width)


def format_result(result: dict[str, Any]) -> str:
    """Plain-text table of an :meth:`EvalResult.to_dict` (also used on a loaded eval.json)."""
    info, summary = result["info"], result["summary"]
    lines = [
        (f"frames {info['frames']}, points {info['points']:,} (evaluated {info['evaluated_points']:,}, "
        f"class 0 ignored {info['ignored_points']:,}), predicted segments {info['pred_segments']:,}, "
        f"unlabelled predicted points {info['unlabelled_pred_points']:,}"),
        "",
        " ".join(name.rjust(7) for name in SUMMARY_COLUMNS),
        " ".join(_cell(summary.get(name), 7) for name in SUMMARY_COLUMNS),
    ]
    effort = effort_cells(result)
    if effort:
        lines += ["", "annotator effort (to fix % / in ground / in objects / unlabelled: % of evaluated points)",
                  " ".join(header.rjust(10) for header, _ in effort),
                  " ".join(_cell(value, 10) for _, value in effort)]
    lines += [
        "",
        "class".ljust(16) + "type ".rjust(6) + "".join(CLASS_HEADERS.get(name, name).rjust(10)
                                                       for name in CLASS_COLUMNS),
    ]
    for row in result["per_class"]:
        kind = "thing" if row["thing"] else "stuff"
        if not row["present_in_gt"]:
            kind += "*"
        lines.append(row["class"].ljust(16) + kind.rjust(6)
                     + "".join(_cell(row.get(name), 10) for name in CLASS_COLUMNS))
    lines.append("")
    lines.extend(f"note: {note}" for note in result.get("notes", []))
    if any(not row["present_in_gt"] for row in result["per_class"]):
        lines.append("note: * = class not in the ground truth (only false positives); not in the means.")
    return "\n".join(lines)
