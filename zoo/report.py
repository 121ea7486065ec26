"""The zoo's tables: ``RESULTS.md`` from run results, in our shape and in the paper's, with
learning curves.

Our table gives every (dataset, algorithm) row's best and final evaluation, mean ± std over
seeds, raw and normalised with the dataset's reference scores; a row never mixes identities.
The paper's tables (``configs/paper.yml``: its Tables 1-3 and its data) are given in its shape
beside its numbers, for the datasets where two or more of a table's algorithms ran.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from hdt_agent.zoo.identity import RunIdentityError
from hdt_agent.zoo.records import with_local_facts

__all__ = ["paper_numbers", "summarize", "swing"]

# The paper's numbers for the tasks our datasets mirror: its Tables 1-3 and its data.
PAPER_FILE = Path(__file__).parent / "configs" / "paper.yml"


@functools.cache
def paper_numbers() -> dict[str, Any]:
    """``configs/paper.yml``: ``tasks`` (our dataset id -> the paper's task), ``data`` (task
    -> its data's average episode length and return) and ``tables`` (each with ``title``,
    ``columns``: algorithm -> header, and ``paper``: task -> algorithm -> the paper's value)."""
    return yaml.safe_load(PAPER_FILE.read_text())


def _paper_tables(groups: dict[tuple[str, str], list[dict[str, Any]]]) -> list[str]:
    """The paper's tables, in its shape, for the datasets where two or more of a table's
    algorithms ran: best return, mean ± std over seeds (n), the paper's in brackets; the first
    table also gives our data's average episode length and return beside the paper's."""
    lines = []
    numbers = paper_numbers()
    for number, table in enumerate(numbers["tables"]):
        title, columns, paper = table["title"], table["columns"], table["paper"]
        rows = []
        for dataset_id in sorted({d for d, _ in groups}):
            if sum((dataset_id, algo) in groups for algo in columns) < 2:
                continue
            task = numbers["tasks"].get(dataset_id, "-")
            cells = []
            if number == 0:
                data = next((r["data"] for (d, _), runs in groups.items() if d == dataset_id
                             for r in runs if "data" in r), None)
                theirs = numbers["data"].get(task)
                cells.append((f"{data['mean_length']:.0f} / {data['mean_return']:.1f}"
                              if data else "-") +
                             (f" [{theirs[0]} / {theirs[1]}]" if theirs else ""))
            for algo in columns:
                runs = groups.get((dataset_id, algo))
                best = np.array([r["best_return"] for r in runs]) if runs else None
                ours = f"{best.mean():.1f} ± {best.std():.1f} ({len(runs)})" if runs else "-"
                theirs = paper.get(task, {}).get(algo)
                cells.append(ours + (f" [{theirs:g}]" if theirs is not None else ""))
            rows.append(f"| {dataset_id} | {task} | " + " | ".join(cells) + " |")
        if rows:
            headers = (["data: length / return"] if number == 0 else []) + list(columns.values())
            lines += ["", f"### {title}", "",
                      "| dataset | paper's task | " + " | ".join(headers) + " |",
                      "|---|---|" + "---|" * len(headers), *rows]
    return lines


def _normalised(runs: Sequence[dict[str, Any]], key: str) -> np.ndarray | None:
    """``key`` of ``runs`` normalised with their recorded reference scores (D4RL's
    ``(x - random) / (expert - random)``, as ``minari.get_normalized_score``), ``None`` where
    a run has none."""
    if any(run.get("reference_scores") is None for run in runs):
        return None
    return np.array([(run[key] - run["reference_scores"][0]) /
                     (run["reference_scores"][1] - run["reference_scores"][0]) for run in runs])


def swing(curve: Sequence[Sequence[float]]) -> float:
    """How far a run's return moves from one evaluation to the next once it has learnt: the
    mean absolute change between consecutive evaluations in the second half of its steps
    (``curve``: ``[step, mean return]`` pairs), where a climb from the first evaluations no
    longer counts; 0 with one evaluation there."""
    last = curve[-1][0]
    returns = np.array([mean for step, mean in curve if step >= last / 2], dtype=float)
    return float(np.abs(np.diff(returns)).mean()) if len(returns) > 1 else 0.0


def _swing(runs: Sequence[dict[str, Any]]) -> str:
    """A row's swing, the mean of its runs'; ``-`` where a run recorded no curve."""
    if any(run.get("curve") is None for run in runs):
        return "-"
    return f"{np.mean([swing(run['curve']) for run in runs]):.1f}"


def summarize(results: Sequence[dict[str, Any]], out_dir: str | Path,
              command: str, made_by: Sequence[str] = ()) -> Path:
    """Write ``RESULTS.md`` (mean ± std over seeds, raw and normalised) and curve PNGs.

    :param results: run results from :func:`train_run`.
    :param out_dir: where ``RESULTS.md`` and the figures go.
    :param command: the command that produced the results, written beside the table.
    :param made_by: the commands that trained the runs, when ``command`` only tabulated them
        (``zoo summarize``), listed under it.
    :return: the path of ``RESULTS.md``.
    :raises RunIdentityError: when the seeds of one row had different identities (another
        budget, config or dataset): a row never mixes them.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for result in with_local_facts(results):
        groups.setdefault((result["dataset"], result["algo"]), []).append(result)
    for (dataset_id, algo), runs in groups.items():
        keys = sorted({str(r.get("identity")) for r in runs})
        if len(keys) > 1:
            raise RunIdentityError(f"the runs of {algo} on {dataset_id} had different "
                                   f"identities {keys}: a table row never mixes them")
    rows = dict(groups)
    for (dataset_id, algo), runs in groups.items():
        if all("best_return_trained" in r for r in runs):  # what the weight average changes
            rows[dataset_id, f"{algo} (trained weights)"] = [
                {**r, "best_return": r["best_return_trained"],
                 "final_return": r["final_return_trained"], "curve": r.get("curve_trained")}
                for r in runs]
    lines = ["# Results", "", f"Produced by `{command}`.", ""]
    if made_by:
        lines += ["The runs were trained by:", "", *[f"- `{c}`" for c in made_by], ""]
    # Runs that recorded their wall times get the training wall-clock beside the steps.
    timed = any("train_seconds" in r for r in results)
    lines += [
             "Best: the best evaluation during training (the paper's protocol); final: the last.",
             "Mean ± std over seeds; normalised with the dataset's reference scores (random 0, "
             "expert 1: `minari.get_normalized_score`'s formula). Identity: "
             "the seeds of a row share it (the same dataset files, hyper-parameters, budget and "
             "evaluation; `zoo/identity.py`'s `identity_key`)." +
             (" Train s: the training wall-clock of a run, mean over seeds (evaluations "
              "excluded; `-` for runs recorded without it)." if timed else "") +
             " Swing: how far the return moves from one evaluation to the next in the second "
             "half of the steps, the mean absolute change, mean over seeds (evaluations of a "
             "deterministic policy swing when the policy does: compare rows evaluated as "
             "often).", "",
             f"| dataset | algo | seeds | steps | {'train s | ' if timed else ''}best return "
             "| final return | swing | best normalised | final normalised | identity |",
             "|---|---|---|---|---|---|---|---|---|---|" + ("---|" if timed else "")]
    for (dataset_id, algo), runs in sorted(rows.items()):
        best = np.array([r["best_return"] for r in runs])
        final = np.array([r["final_return"] for r in runs])
        norm_best, norm_final = _normalised(runs, "best_return"), _normalised(runs, "final_return")
        normalised = ("- | -" if norm_best is None or norm_final is None else
                      f"{norm_best.mean():.2f} ± {norm_best.std():.2f} | "
                      f"{norm_final.mean():.2f} ± {norm_final.std():.2f}")
        seconds = ([] if not timed else
                   [f"{np.mean([r['train_seconds'] for r in runs]):.0f}"
                    if all("train_seconds" in r for r in runs) else "-"])
        lines.append(f"| {dataset_id} | {algo} | {len(runs)} | "
                     f"{' | '.join([str(runs[0]['steps']), *seconds])} | "
                     f"{best.mean():.2f} ± {best.std():.2f} | {final.mean():.2f} ± "
                     f"{final.std():.2f} | {_swing(runs)} | {normalised} | "
                     f"{runs[0].get('identity', '-')} |")
    paper_tables = _paper_tables(groups)
    if paper_tables:
        lines += ["", "## In the paper's shape", "",
                  "Best return during training, mean ± std over seeds (number of seeds); the "
                  "paper's value, at 100k steps, in brackets where it has the task."]
        lines += paper_tables
    lines += _plot_curves(groups, out_dir)
    path = out_dir / "RESULTS.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _plot_curves(groups: dict[tuple[str, str], list[dict[str, Any]]], out_dir: Path) -> list[str]:
    """One PNG of evaluation return against gradient steps per dataset, an algorithm's mean
    ± std over seeds a line; the Markdown lines that show them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = []
    for dataset_id in sorted({d for d, _ in groups}):
        figure, axis = plt.subplots(figsize=(6, 4))
        for (d, algo), runs in sorted(groups.items()):
            if d != dataset_id:
                continue
            steps = [s for s, _ in runs[0]["curve"]]
            curves = np.array([[m for _, m in r["curve"]][: len(steps)] for r in runs])
            mean, std = curves.mean(axis=0), curves.std(axis=0)
            axis.plot(steps, mean, label=algo)
            axis.fill_between(steps, mean - std, mean + std, alpha=0.2)
        axis.set_xlabel("gradient steps")
        axis.set_ylabel("evaluation return")
        axis.set_title(dataset_id)
        axis.legend()
        figure.tight_layout()
        name = f"curve_{dataset_id.replace('/', '_')}.png"
        figure.savefig(out_dir / name, dpi=100)
        plt.close(figure)
        lines += ["", f"![{dataset_id}]({name})"]
    return lines
