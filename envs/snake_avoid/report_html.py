"""report.html: one self-contained page of an evaluation, built from report.json's schema
(docs/evaluation.md) and the files the evaluation wrote beside it.

    from snake_avoid import report_html
    report_html.write(json.loads((out / "report.json").read_text()), out)  # -> out / "report.html"

The page holds the summary (a row per designer), success per family, per obstacle count and
with or without walls, the failures by kind, obstacle and link, the paired comparisons (exact
McNemar p), the plots (`*.png` in the folder) and, per designer, the animated episodes found in
`animations/` (`<designer>_<scenario>.gif`, see `animation_path`), each captioned from its
episode record: passed, or how it failed, naming the obstacle (or wall) and the link. Everything
is embedded (images as base64 data URIs, the stylesheet inline): no script, no request, so it
opens offline and can be mailed as one file. Every text from the report is escaped.
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
import re
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from snake_avoid.scenarios import Scenario

__all__ = ["ANIMATIONS_DIR", "PLOTS", "animation_path", "describe_failure", "outcome_place", "render", "slug", "write"]

#: Plots the evaluation writes, in the page's order (other `*.png` of the folder follow).
PLOTS: dict[str, str] = {
    "trajectories.png": "Head-wheel paths of every designer on one scenario of each family.",
    "success_vs_size.png": "Success rate against the widest obstacle's size (terciles of the set).",
}
ANIMATIONS_DIR = "animations"

STYLE = """
:root { --fg: #1d2330; --muted: #5b6475; --line: #d9dde5; --head: #eef1f6; --ok: #17753a; --bad: #b3261e; }
* { box-sizing: border-box; }
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif;
       color: var(--fg); background: #fafbfc; margin: 0; }
main { max-width: 1240px; margin: 0 auto; padding: 20px 28px 48px; }
h1 { font-size: 26px; margin: 8px 0 4px; }
h2 { font-size: 19px; margin: 30px 0 8px; padding-bottom: 4px; border-bottom: 2px solid var(--line); }
h3 { font-size: 16px; margin: 18px 0 6px; }
p, li { max-width: 80ch; }
.meta { color: var(--muted); margin: 0 0 4px; }
.meta code { color: var(--fg); }
code { font: 13px ui-monospace, "DejaVu Sans Mono", monospace; background: var(--head); padding: 0 3px;
       border-radius: 3px; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; margin: 6px 0 10px; background: #fff; font-size: 14px;
        font-variant-numeric: tabular-nums; }
th, td { border: 1px solid var(--line); padding: 4px 7px; }
th { background: var(--head); text-align: left; font-weight: 600; }
td.num, th.num { text-align: right; white-space: nowrap; }
tbody tr:nth-child(even) td { background: #f6f7f9; }
td.name { font-weight: 600; white-space: nowrap; }
td.name .ci { font-weight: 400; }
.ci { color: var(--muted); font-size: 12px; }
.sig { color: var(--bad); font-weight: 600; }
.note { color: var(--muted); font-size: 13px; }
figure { margin: 10px 0 16px; }
.plots { display: flex; flex-wrap: wrap; gap: 16px; align-items: flex-start; }
figure.plot { margin: 0; max-width: 100%; }
figure.plot img { max-width: 100%; height: auto; border: 1px solid var(--line); background: #fff; }
figcaption { color: var(--muted); font-size: 13px; margin-top: 4px; }
figure.plot figcaption { max-width: 52ch; }
.cards { display: flex; flex-wrap: wrap; gap: 14px; }
.card { width: 262px; margin: 0; padding: 10px; background: #fff; border: 1px solid var(--line);
        border-radius: 6px; }
.card img { display: block; width: 240px; height: auto; image-rendering: pixelated; }
.card figcaption { color: var(--fg); }
.card.failed { border-color: #e3a7a2; }
.tag { display: inline-block; font-size: 12px; font-weight: 600; padding: 0 6px; border-radius: 9px;
       color: #fff; margin-right: 4px; }
.tag.ok { background: var(--ok); }
.tag.bad { background: var(--bad); }
"""

#: (header, summary key, meaning) of the summary table.
SUMMARY_COLUMNS: list[tuple[str, str, str]] = [
    ("episodes", "episodes", "scenarios run"),
    ("success", "success_rate", "share passed without contact, with its Wilson 95% interval"),
    ("contact", "contact_rate", "share ended by a contact"),
    ("timeout", "timeout_rate", "share that ran out of time"),
    ("numerical", "numerical_failure_rate", "share ended by a numerical failure"),
    ("clear [m]", "mean_min_clearance", "mean of each episode's smallest gap to obstacles and walls"),
    ("axis [m]", "mean_max_axis_offset", "mean of each episode's largest trace-axis offset (the detour)"),
    ("xpath [m]", "mean_extra_path", "mean path beyond the nominal gait's for the same progress"),
    ("J/m", "energy_per_metre", "joint work per metre of progress"),
    ("t_pass [s]", "mean_time_to_pass", "mean time until the whole body has passed (successes)"),
    ("switches", "mean_switches", "mean number of trace switches per episode"),
    ("saturated", "mean_torque_saturation", "mean share of integration steps with a joint torque at its limit"),
]


def slug(spec: str) -> str:
    """A designer's spec as a file name's stem: `ppo:runs/x` -> `ppo_runs_x` (every character but
    letters, digits, `.`, `-` and `_` replaced by `_`; a long one cut, with a hash of the whole)."""
    stem = re.sub(r"[^\w.-]", "_", spec, flags=re.ASCII)
    if len(stem) > 80:
        stem = f"{stem[:60]}_{hashlib.sha256(spec.encode()).hexdigest()[:12]}"
    return stem


def animation_path(out: Path, spec: str, scenario: int) -> Path:
    """Where the evaluation writes, and this page looks for, a designer's animated episode."""
    return out / ANIMATIONS_DIR / f"{slug(spec)}_{scenario}.gif"


def e(value: Any) -> str:
    """`value` as escaped HTML text."""
    return html.escape(str(value), quote=True)


def data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def percent(x: float) -> str:
    return f"{100 * x:.1f}%"


def number(x: float | None, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def obstacle_name(target: int | str | None, scenario: Scenario | None = None) -> str:
    """`failed_obstacle` in words: "obstacle 2 (rect 0.60 x 0.40 m at x = 0.90, y = 9.00 m)" (the
    geometry when the scenario is known), "the left wall"."""
    if target is None:
        return "nothing"
    if isinstance(target, str):
        return "the " + target.replace("_", " ")
    name = f"obstacle {target}"
    if scenario is not None and 0 <= target < len(scenario.obstacles):
        o = scenario.obstacles[target]
        size = f"rect {o.width:.2f} x {o.depth:.2f} m" if o.shape == "rect" else f"circle r = {o.radius:.2f} m"
        name += f" ({size} at x = {o.x:.2f}, y = {o.y:.2f} m)"
    return name


def link_name(link: int | None) -> str:
    if link is None:
        return "no link"
    return f"link {link}" + (" (the head link)" if link == 0 else "")


def outcome_place(record: dict[str, Any], scenario: Scenario | None = None) -> str:
    """Where a failed episode ended, in words ("obstacle 2 hit by link 0 (the head link)");
    "passed in 21.5 s" for a success."""
    if record["success"]:
        return f"passed in {number(record['time_to_pass'], 1)} s"
    where = obstacle_name(record["failed_obstacle"], scenario)
    link = link_name(record["failed_link"])
    if record["failure"] == "contact":
        return f"{where} hit by {link}"
    return f"ended nearest to {where}, {link} nearest to it"


def describe_failure(record: dict[str, Any], scenario: Scenario | None = None) -> str:
    """An episode record's outcome in words, e.g. "contact: obstacle 2 hit by link 0 (the head
    link)", "timeout: ended nearest to the left wall, link 3 nearest to it"; "passed in 21.5 s"
    for a success."""
    place = outcome_place(record, scenario)
    return place if record["success"] else f"{record['failure']}: {place}"


def set_description(s: dict[str, Any]) -> str:
    count = s.get("count")
    if "name" in s:
        text = f"frozen set <code>{e(s['name'])}</code> ({e(s.get('role', ''))}): family {e(s.get('family'))}"
        if s.get("kwargs"):
            text += f" {e(json.dumps(s['kwargs'], sort_keys=True))}"
        text += f", seed {e(s.get('seed'))}"
    elif "file" in s:
        text = f"scenario file <code>{e(s['file'])}</code>"
    elif "family" in s:
        text = f"ad hoc draw: family {e(s['family'])}"
        if s.get("kwargs"):
            text += f" {e(json.dumps(s['kwargs'], sort_keys=True))}"
        text += f", seed {e(s.get('seed'))}"
    else:
        text = "scenarios given in code"
    sha = str(s.get("sha256", ""))
    return f"{text}; {e(count)} scenarios" + (f", sha256 <code>{e(sha[:16])}</code>" if sha else "")


def summary_table(policies: dict[str, Any]) -> str:
    head = "".join(f'<th class="num" title="{e(meaning)}">{e(h)}</th>' for h, _, meaning in SUMMARY_COLUMNS)
    rows = []
    for name, entry in policies.items():
        s = entry["summary"]
        env_id = e(entry.get("env_id", ""))
        cells = [f'<td class="name">{e(name)}<br><span class="ci">{env_id}</span></td>']
        for _, key, _ in SUMMARY_COLUMNS:
            value = s.get(key)
            if key == "episodes":
                text = e(value)
            elif key == "success_rate":
                lo, hi = s["success_ci95"]
                text = f'{percent(value)}<br><span class="ci">[{lo:.2f}, {hi:.2f}]</span>'
            elif key == "mean_torque_saturation":
                text = "-" if value is None else percent(value)
            elif key.endswith("_rate"):
                text = percent(value)
            else:
                text = number(value, 1 if key == "mean_time_to_pass" else 2)
            cells.append(f'<td class="num">{text}</td>')
        rows.append(f'<tr data-policy="{e(name)}">{"".join(cells)}</tr>')
    legend = "".join(f"<li><b>{e(h)}</b>: {e(meaning)}</li>" for h, _, meaning in SUMMARY_COLUMNS[1:])
    return (
        '<div class="scroll"><table id="summary"><thead><tr><th>designer (env)</th>'
        f"{head}</tr></thead><tbody>{''.join(rows)}</tbody></table></div>"
        f'<details><summary class="note">What the columns mean</summary><ul class="note">{legend}</ul></details>'
    )


def group_kind(group: str) -> str:
    if group.endswith("_obstacles"):
        return "count"
    if group in ("with_walls", "open_field"):
        return "walls"
    return "family"


def group_order(group: str) -> tuple[int, str]:
    head = group.split("_", 1)[0]
    return (int(head), group) if group.endswith("_obstacles") and head.isdigit() else (0, group)


def groups_table(policies: dict[str, Any], kind: str, table_id: str, label: str) -> str:
    """Success per group (rows) and designer (columns); empty if no designer has such groups."""
    groups = sorted(
        {g for entry in policies.values() for g in entry.get("families", {}) if group_kind(g) == kind}, key=group_order
    )
    if not groups:
        return ""
    names = list(policies)
    head = numeric_headers(names)
    rows = []
    for g in groups:
        episodes = next((p["families"][g]["episodes"] for p in policies.values() if g in p.get("families", {})), 0)
        label_text = "1 obstacle" if g == "1_obstacles" else g.replace("_", " ")
        cells = [f'<td class="name">{e(label_text)}</td>', f'<td class="num">{e(episodes)}</td>']
        for n in names:
            s = policies[n].get("families", {}).get(g)
            if s is None:
                cells.append('<td class="num">-</td>')
            else:
                lo, hi = s["success_ci95"]
                cells.append(
                    f'<td class="num">{percent(s["success_rate"])} <span class="ci">[{lo:.2f}, {hi:.2f}]</span></td>'
                )
        rows.append(f'<tr data-group="{e(g)}">{"".join(cells)}</tr>')
    return (
        f'<h3>{e(label)}</h3><div class="scroll"><table id="{e(table_id)}"><thead><tr><th>{e(kind)}</th>'
        f'<th class="num">episodes</th>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table></div>'
    )


def top(counter: Counter[Any], describe: Any, limit: int = 4) -> str:
    items = sorted(counter.items(), key=lambda kv: (-kv[1], str(kv[0])))
    text = ", ".join(f"{e(describe(k))}: {n}" for k, n in items[:limit])
    return text + (", ..." if len(items) > limit else "") if text else "-"


def numeric_headers(names: Sequence[str]) -> str:
    return "".join(f'<th class="num">{e(n)}</th>' for n in names)


def failures_table(episodes: dict[str, list[dict[str, Any]]]) -> str:
    kinds_header = ("failures", "contact", "timeout", "numerical")
    rows = []
    for name, records in episodes.items():
        failed = [r for r in records if not r["success"]]
        kinds = Counter(r["failure"] for r in failed)
        targets = Counter(r["failed_obstacle"] for r in failed if r["failed_obstacle"] is not None)
        links = Counter(r["failed_link"] for r in failed if r["failed_link"] is not None)
        rows.append(
            f'<tr data-policy="{e(name)}"><td class="name">{e(name)}</td><td class="num">{len(failed)}</td>'
            f'<td class="num">{kinds.get("contact", 0)}</td><td class="num">{kinds.get("timeout", 0)}</td>'
            f'<td class="num">{kinds.get("numerical", 0)}</td>'
            f"<td>{top(targets, obstacle_name)}</td><td>{top(links, link_name)}</td></tr>"
        )
    return (
        f'<div class="scroll"><table id="failures"><thead><tr><th>designer</th>{numeric_headers(kinds_header)}'
        "<th>nearest obstacle or wall (index by y)</th><th>nearest link</th></tr></thead>"
        f"<tbody>{''.join(rows)}</tbody></table></div>"
    )


def paired_table(pairs: Sequence[dict[str, Any]]) -> str:
    if not pairs:
        return '<p class="note">One designer: nothing to pair.</p>'
    rows = []
    for p in pairs:
        pv = p["mcnemar_p"]
        sig = ' class="num sig"' if pv < 0.05 else ' class="num"'
        rows.append(
            f'<tr><td class="name">{e(p["a"])}</td><td class="name">{e(p["b"])}</td>'
            f'<td class="num">{e(p["both_succeed"])}</td><td class="num">{e(p["only_a"])}</td>'
            f'<td class="num">{e(p["only_b"])}</td><td class="num">{e(p["both_fail"])}</td>'
            f"<td{sig}>{pv:.2g}</td></tr>"
        )
    return (
        '<div class="scroll"><table id="paired"><thead><tr><th>a</th><th>b</th>'
        f"{numeric_headers(('both pass', 'only a', 'only b', 'neither', 'McNemar p'))}</tr></thead>"
        f"<tbody>{''.join(rows)}</tbody></table></div>"
        '<p class="note">Only the discordant scenarios (only a, only b) say which designer is better; p is the '
        "exact two-sided McNemar test of those counts (in red below 0.05).</p>"
    )


def plots_section(out: Path) -> str:
    pngs = [out / name for name in PLOTS if (out / name).is_file()]
    pngs += sorted(p for p in out.glob("*.png") if p.name not in PLOTS)
    if not pngs:
        return '<p class="note">No plots in the folder.</p>'
    figures = []
    for p in pngs:
        caption = PLOTS.get(p.name, p.name)
        figures.append(
            f'<figure class="plot"><img src="{data_uri(p, "image/png")}" alt="{e(p.name)}">'
            f"<figcaption><code>{e(p.name)}</code>: {e(caption)}</figcaption></figure>"
        )
    return f'<div class="plots">{"".join(figures)}</div>'


def animations_section(
    out: Path, episodes: dict[str, list[dict[str, Any]]], scenarios: Sequence[Scenario] | None
) -> str:
    parts = []
    for name, records in episodes.items():
        cards = []
        for r in sorted(records, key=lambda r: (bool(r["success"]), int(r["scenario"]))):  # failures first
            gif = animation_path(out, name, int(r["scenario"]))
            if not gif.is_file():
                continue
            i = int(r["scenario"])
            sc = scenarios[i] if scenarios is not None and i < len(scenarios) else None
            outcome = describe_failure(r, sc)
            place = outcome_place(r, sc)
            walls = "walls" if r["corridor"] else "open field"
            tag = (
                '<span class="tag ok">passed</span>'
                if r["success"]
                else f'<span class="tag bad">{e(r["failure"])}</span>'
            )
            cards.append(
                f'<figure class="card{"" if r["success"] else " failed"}" id="anim-{e(slug(name))}-{i}">'
                f'<img src="{data_uri(gif, "image/gif")}" alt="{e(name)}, scenario {i}: {e(outcome)}">'
                f"<figcaption>{tag}<b>scenario {i}</b> ({e(r['family'])}, {e(r['obstacles'])} obstacles, {walls}), "
                f"{e(r['steps'])} steps: {e(place)}</figcaption></figure>"
            )
        body = f'<div class="cards">{"".join(cards)}</div>' if cards else '<p class="note">No animated episodes.</p>'
        parts.append(f'<h3 id="episodes-{e(slug(name))}">{e(name)}</h3>{body}')
    return "".join(parts)


def designer_order(report: dict[str, Any]) -> list[str]:
    """The designers in the evaluation's order: report.json sorts its keys, but `paired` lists
    every pair in that order."""
    order = dict.fromkeys(x for p in report.get("paired", []) for x in (p["a"], p["b"]))
    return [*(k for k in order if k in report["policies"]), *(k for k in report["policies"] if k not in order)]


def render(report: dict[str, Any], out: Path, scenarios: Sequence[Scenario] | None = None) -> str:
    """The page of `report` (report.json's dict) as HTML text, embedding the plots and animations
    found in `out`; `scenarios` (the evaluated ones, in order) adds each failing obstacle's shape
    and place to the captions."""
    names = designer_order(report)
    policies: dict[str, Any] = {k: report["policies"][k] for k in names}
    given = report.get("episodes", {})
    episodes: dict[str, list[dict[str, Any]]] = {k: given[k] for k in names if k in given}
    env = report.get("env", {})
    overrides = env.get("overrides") or {}
    groups = "".join(
        groups_table(policies, kind, f"by-{kind}", label)
        for kind, label in (
            ("family", "Per family"),
            ("count", "Per obstacle count"),
            ("walls", "With and without walls"),
        )
    )
    sections: Iterable[str] = (
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        '<link rel="icon" href="data:,">',
        f"<title>SnakeAvoid evaluation: {e(', '.join(policies))}</title>",
        f"<style>{STYLE}</style></head><body><main>",
        "<h1>SnakeAvoid evaluation</h1>",
        f'<p class="meta">{set_description(report.get("set", {}))}</p>',
        f'<p class="meta">baselines\' env <code>{e(env.get("id", ""))}</code>'
        + (f", overrides <code>{e(json.dumps(overrides, sort_keys=True))}</code>" if overrides else "")
        + f"; snake_avoid {e(report.get('package_version', ''))}, report schema {e(report.get('schema_version', ''))}"
        "</p>",
        '<h2 id="summary-heading">Summary</h2>',
        summary_table(policies),
        '<h2 id="groups-heading">Success by kind of scene</h2>',
        groups or '<p class="note">No groups.</p>',
        '<h2 id="failures-heading">Failures</h2>',
        '<p class="note">Where each failed episode ended: the obstacle (index by y, 0 first) or wall nearest to the '
        "body, and the link nearest to it (0: the head link).</p>",
        failures_table(episodes),
        '<h2 id="paired-heading">Paired comparisons (same scenarios)</h2>',
        paired_table(report.get("paired", [])),
        '<h2 id="plots-heading">Plots</h2>',
        plots_section(out),
        '<h2 id="episodes-heading">Episodes</h2>',
        '<p class="note">A few episodes of each designer, failures first, replayed by the evaluation (the follow '
        "camera; the last frame held, framed in red for a failure; a red dot marks a contact).</p>",
        animations_section(out, episodes, scenarios),
        "</main></body></html>\n",
    )
    return "\n".join(sections)


def write(report: dict[str, Any], out: Path, scenarios: Sequence[Scenario] | None = None) -> Path:
    """Write `out / "report.html"` (see `render`), whole or not at all; its path."""
    path = out / "report.html"
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(render(report, out, scenarios), encoding="utf-8")
    tmp.replace(path)
    return path
