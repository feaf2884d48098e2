"""Paired comparison of ``cobot evaluate`` runs on the same seeds: is B better than A?

``python -m baselines.analysis.paired --row navigation --base A/evaluation.json [A2/evaluation.json ...]
--other B/evaluation.json [B2 ...]`` joins the episodes of one row by seed (the files of one
side are pooled: e.g. the seeds 20000+ and 30000+ runs), counts the episodes each side won
that the other lost and gives the exact two-sided McNemar p-value of those discordant pairs
(binomial, p = 1/2). ``--other`` may be given several times, one per seed of a training
configuration: each is compared with the base, and their success rates get a mean with a
Student-t 95 % interval over the seeds.

``--metrics time energy`` (the default) also compares those per-episode figures on the seeds
that *both* sides won (a faster arrival only counts where both arrived): the two means, the
mean paired difference (other - base) and the two-sided Wilcoxon signed-rank p-value
(:func:`scipy.stats.wilcoxon`) of the differences.
"""

from __future__ import annotations

import argparse
import json
import math
from math import comb
from pathlib import Path
from typing import Any


def episodes(files: list[Path], row: str) -> dict[int, dict[str, Any]]:
    """Seed -> the episode record of ``row`` in ``files`` (ValueError naming a file without
    the row, or a seed given twice)."""
    out: dict[int, dict[str, Any]] = {}
    for f in files:
        cells = [c for c in json.loads(Path(f).read_text())["results"]
                 if c["summary"].get("row") == row]
        if not cells:
            raise ValueError(f"{f}: no row {row!r}")
        for e in cells[0]["episodes"]:
            if e["seed"] in out:
                raise ValueError(f"{f}: seed {e['seed']} of row {row!r} is already in the pool")
            out[e["seed"]] = e
    return out


def episode_success(files: list[Path], row: str) -> dict[int, bool]:
    """Seed -> success of ``row``'s episodes in ``files`` (errors as :func:`episodes`)."""
    return {s: bool(e["success"]) for s, e in episodes(files, row).items()}


def compare_metric(base: dict[int, dict[str, Any]], other: dict[int, dict[str, Any]],
                   metric: str) -> dict[str, float]:
    """``metric`` on the seeds both sides won: means, mean paired difference (other - base)
    and the two-sided Wilcoxon signed-rank p (1.0 when every difference is 0). ValueError
    naming the metric when an episode lacks it or no seed was won by both."""
    from scipy.stats import wilcoxon

    seeds = sorted(s for s in set(base) & set(other)
                   if base[s]["success"] and other[s]["success"])
    if not seeds:
        raise ValueError(f"metric {metric!r}: no seed won by both sides")
    try:
        a = [float(base[s][metric]) for s in seeds]
        b = [float(other[s][metric]) for s in seeds]
    except KeyError:
        raise ValueError(f"metric {metric!r}: not in the episode records") from None
    diff = [y - x for x, y in zip(a, b, strict=True)]
    p = 1.0 if not any(diff) else float(wilcoxon(b, a).pvalue)
    return {"episodes": len(seeds), "base": sum(a) / len(a), "other": sum(b) / len(b),
            "diff": sum(diff) / len(diff), "p": p}


def mcnemar_exact(wins: int, losses: int) -> float:
    """Exact two-sided McNemar p-value of ``wins`` against ``losses`` discordant pairs."""
    n, k = wins + losses, min(wins, losses)
    if n == 0:
        return 1.0
    return min(1.0, 2 * sum(comb(n, i) for i in range(k + 1)) / 2**n)


def compare(base: dict[int, bool], other: dict[int, bool]) -> dict[str, float]:
    """Both success rates on the common seeds, B's wins and losses, and the p-value."""
    seeds = sorted(set(base) & set(other))
    if not seeds:
        raise ValueError("the two sides share no seed")
    wins = sum(other[s] and not base[s] for s in seeds)
    losses = sum(base[s] and not other[s] for s in seeds)
    return {"episodes": len(seeds), "base": sum(base[s] for s in seeds) / len(seeds),
            "other": sum(other[s] for s in seeds) / len(seeds), "wins": wins,
            "losses": losses, "p": mcnemar_exact(wins, losses)}


def mean_interval(rates: list[float]) -> tuple[float, float, float]:
    """Mean of ``rates`` and its Student-t 95 % interval (the mean twice for one rate)."""
    from baselines.analysis.curves import t_quantile_975

    m = sum(rates) / len(rates)
    if len(rates) < 2:
        return m, m, m
    sd = math.sqrt(sum((r - m) ** 2 for r in rates) / (len(rates) - 1))
    half = t_quantile_975(len(rates) - 1) * sd / math.sqrt(len(rates))
    return m, m - half, m + half


def main(argv: list[str] | None = None, prog: str | None = None) -> None:
    """Command-line entry."""
    p = argparse.ArgumentParser(prog=prog, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--row", required=True)
    p.add_argument("--base", nargs="+", type=Path, required=True)
    p.add_argument("--other", nargs="+", type=Path, action="append", required=True)
    p.add_argument("--metrics", nargs="*", default=["time", "energy"],
                   help="per-episode figures compared on the seeds both won")
    args = p.parse_args(argv)
    try:
        base_eps = episodes(args.base, args.row)
        others = [episodes(o, args.row) for o in args.other]
        base = {s: bool(e["success"]) for s, e in base_eps.items()}
        results = [compare(base, {s: bool(e["success"]) for s, e in o.items()}) for o in others]
        metrics = [[compare_metric(base_eps, o, m) for m in args.metrics] for o in others]
    except ValueError as exc:
        p.error(str(exc))
    print("| other | episodes | base success | other success | other wins | other losses | McNemar p |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for files, r in zip(args.other, results, strict=True):
        print(f"| {files[0].parent.name} | {r['episodes']} | {r['base']:.2%} | {r['other']:.2%} | "
              f"{r['wins']} | {r['losses']} | {r['p']:.3f} |")
    if len(results) > 1:
        m, lo, hi = mean_interval([r["other"] for r in results])
        print(f"mean of the {len(results)} others: {m:.2%} [{lo:.2%}, {hi:.2%}] (Student t 95 %)")
    if args.metrics:
        print("\non the seeds both sides won:\n")
        print("| other | metric | episodes | base mean | other mean | mean difference | Wilcoxon p |")
        print("|---|---|---:|---:|---:|---:|---:|")
        for files, rows in zip(args.other, metrics, strict=True):
            for m_name, r in zip(args.metrics, rows, strict=True):
                print(f"| {files[0].parent.name} | {m_name} | {r['episodes']} | {r['base']:.4g} | "
                      f"{r['other']:.4g} | {r['diff']:+.4g} | {r['p']:.2g} |")


if __name__ == "__main__":
    main()
