"""The beyond report's document: a section per question (its variants' table, figure, paired comparisons,
measured sentences and hypothesis), the verdict table collected on the way, and the short forms of the
evidence the verdicts quote."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from backend.reproduction import figures
from backend.reproduction.comparison import (
    Comparison,
    Row,
    Variant,
    compare,
    comparison_table,
    confidence,
    pct,
    row_of,
    sentence,
    variant_table,
)
from backend.reproduction.metrics import gap
from backend.reproduction.stats import p_text


def rows_of(results: dict[str, Any], variants: list[Variant], reference: float | None) -> dict[str, Row]:
    rows = (row_of(results, v, reference) for v in variants)
    return {r.name: r for r in rows if r is not None}


def curves_of(results: dict[str, Any], variants: list[Variant]) -> dict[str, Any]:
    out = {}
    for label, algorithm, name in variants:
        entry = results["experiments"].get(label)
        if entry is not None and algorithm in entry["curves"] and entry["curves"][algorithm]["time"]:
            out[name] = entry["curves"][algorithm]
    return out


def figure(
    results: dict[str, Any], variants: list[Variant], ref: float | None, title: str, path: Path
) -> str:
    figures.overlaid(curves_of(results, variants), reference=ref, title=title, path=path)
    return f"![{title}]({path.name})"


def sweep_table(entry: dict[str, Any], reference: float) -> list[str]:
    sweep = entry["sweep"]
    out = [
        "| rank | settings | runs | final mean [95% CI] | final gap |",
        "|---|---|---|---|---|",
    ]
    for rank, index in enumerate(sweep["ranking"], 1):
        point = sweep["points"][index]
        s = point["score"]
        settings = ", ".join(f"{k} = {v}" for k, v in point["params"].items())
        ci = "" if s["ci_low"] is None else f" [{s['ci_low']:.1f}, {s['ci_high']:.1f}]"
        value = "—" if s["value"] is None else f"{s['value']:.1f}{ci}"
        g = "—" if s["value"] is None else pct(gap(s["value"], reference))
        out.append(f"| {rank} | {settings} | {s['runs']} | {value} | {g} |")
    return out


def ties(entry: dict[str, Any]) -> int:
    """How many of the sweep's points have a final-return CI that overlaps the top point's."""
    sweep = entry["sweep"]
    top = sweep["points"][sweep["ranking"][0]]["score"]
    return sum(
        1
        for i in sweep["ranking"][1:]
        if (s := sweep["points"][i]["score"])["ci_high"] is not None
        and top["ci_low"] is not None
        and s["ci_high"] >= top["ci_low"]
    )


class Report:
    """The document as it is assembled: sections in order, the verdict table's lines collected on the way."""

    def __init__(self, results: dict[str, Any], out_dir: Path) -> None:
        self.results = results
        self.out_dir = out_dir
        self.reference: float | None = results["reference"].get("mean_return")
        self.lines: list[str] = []
        self.verdicts: list[str] = []

    def rows(self, variants: list[Variant], *, judged: bool = True) -> dict[str, Row]:
        return rows_of(self.results, variants, self.reference if judged else None)

    def section(
        self,
        title: str,
        question: str,
        variants: list[Variant],
        figure_name: str,
        comparisons: list[Comparison],
        extra: list[str],
        note: str | None = None,
        *,
        judged: bool = True,
    ) -> None:
        rows = list(self.rows(variants, judged=judged).values())
        ref = self.reference if judged else None
        self.lines += [f"## {title}", "", question, "", *variant_table(rows), ""]
        path = self.out_dir / f"beyond-{figure_name}.png"
        self.lines += [figure(self.results, variants, ref, title, path), ""]
        if comparisons:
            self.lines += [*comparison_table(comparisons), ""]
            self.lines += [f"- **Measured**: {sentence(c)}." for c in comparisons]
        self.lines += [*extra, ""]
        if note:
            self.lines += [f"*Hypothesis, not measured*: {note}", ""]

    def verdict(self, question: str, answer: str, evidence: str, p: float | None, caveat: str = "") -> None:
        sure = "—" if p is None else confidence(p)
        self.verdicts.append(
            f"| {question} | {answer} | {evidence} | {sure}{'; ' + caveat if caveat else ''} |"
        )


def compared(rows: dict[str, Row], pairs: list[tuple[str, str]]) -> list[Comparison]:
    return [compare(rows[a], rows[b]) for a, b in pairs if a in rows and b in rows]


SHORT = {
    "return at 15 s": "15 s",
    "return at 30 s": "30 s",
    "mean return over the run (AUC)": "AUC",
    "final return": "final",
}


def evidence(c: Comparison, *, decisive: bool = False) -> str:
    """Each compared statistic's paired difference and p, tersely; ``decisive``: only the statistic with the
    smallest p and the final one."""
    tests = {m: t for m, t in c.tests.items() if not t.identical}
    if decisive and tests:
        best = min(tests, key=lambda m: tests[m].p)
        tests = {m: t for m, t in tests.items() if m in (best, "final return")}
    return ", ".join(f"{SHORT[m]} {t.difference:+.1f} ({p_text(t.p)})" for m, t in tests.items())


def grouped(comparisons: list[Comparison], *, name: Callable[[Comparison], str] | None = None) -> str:
    """The variants by what the paired tests say of them: "early: faster; …: a, b; …: c"."""
    groups: dict[str, list[str]] = {}
    for c in comparisons:
        groups.setdefault(c.summary(), []).append(name(c) if name else c.variant.name)
    return "; ".join(f"**{', '.join(names)}** — {summary}" for summary, names in groups.items())


def speed_answer(comparisons: list[Comparison]) -> tuple[str, str, float | None]:
    """The verdict line of a "does it learn faster" question over several variants."""
    if not comparisons:
        return "not measured", "", None
    shown = "; ".join(f"{c.variant.name}: {evidence(c, decisive=True)}" for c in comparisons)
    return grouped(comparisons), shown, min(c.strongest_p() for c in comparisons)
