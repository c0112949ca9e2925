"""Plain-text tables of Monte Carlo summaries (terminal and Markdown), and a progress bar."""
import sys

from .runkey import RunKey


def fmt(x, spec="%.3f"):
    """Format a number, or '-' for None."""
    return "-" if x is None else spec % x


def markdown_table(header, rows):
    """A GitHub-flavoured Markdown table."""
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def text_table(header, rows):
    """A fixed-width text table for the terminal."""
    cols = list(zip(*([header] + [[str(c) for c in r] for r in rows])))
    w = [max(len(c) for c in col) for col in cols]
    line = lambda r: "  ".join(str(c).rjust(n) for c, n in zip(r, w))  # noqa: E731
    return "\n".join([line(header), line(["-" * n for n in w])] + [line(r) for r in rows])


def per_state_rows(sc, summary, rules, reference=RunKey("centralized"), baseline=RunKey("isolated")):
    """Rows (robot, variable, RMSE per rule, ratios to baseline and reference, NEES per rule);
    ``rules``, ``reference`` and ``baseline`` are :class:`~fgddf_ros.analysis.runkey.RunKey` s."""
    rows = []
    for robot, rb in sc.robots.items():
        for v in rb.variables:
            key = (robot, v.name)
            row = [robot, v.name]
            for rule in rules:
                row.append(fmt(summary[rule]["variables"][key]["rmse"]))
            for rule in rules:
                if rule in (reference, baseline):
                    continue
                d = summary[rule]["variables"][key]
                if baseline in summary:
                    row.append(fmt(d["rmse"] / summary[baseline]["variables"][key]["rmse"]))
                if reference in summary:
                    row.append(fmt(d["rmse"] / summary[reference]["variables"][key]["rmse"]))
            for rule in rules:
                d = summary[rule]["variables"][key]
                row.append("%s/%d" % (fmt(d["nees_mean"], "%.2f"), d["dim"]))
            rows.append(row)
    header = ["robot", "state"] + ["RMSE %s" % r for r in rules]
    for rule in rules:
        if rule in (reference, baseline):
            continue
        if baseline in summary:
            header.append("%s/iso" % rule)
        if reference in summary:
            header.append("%s/cen" % rule)
    header += ["NEES %s" % r for r in rules]
    return header, rows


def progress(iterable, total, desc):
    """A tqdm progress bar on a terminal, a plain iterator elsewhere."""
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return iterable
    return tqdm(iterable, total=total, desc=desc, disable=not sys.stderr.isatty(), dynamic_ncols=True,
                leave=False)
