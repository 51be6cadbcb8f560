"""The latent space: PCA of the learned Cs(0), and where the Cs(0) found for new trials land.

The paper (Sec. VI, Fig. 6) projects the training sequences' Cs(0) on principal components: one
component separates the tool (their PC2, 32.07 %), another orders the action (grip strength and
tilt, their PC3), and the Cs(0) found for untrained ingredients land near trained ingredients with
similar characteristics. Here: the PCA (scikit-learn) of a model's learned Cs(0), each component's
contribution rate, each component's **tool separability** (the accuracy of the best single
threshold on that component at telling ladle sequences from turner sequences: 1.0 means the tool is
linearly separable on it alone), and, given a study folder from ``toolsense evaluate``, the found
Cs(0) of its trials projected into the same components.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.decomposition import PCA

from ..atomic import atomic_path, finished_files
from ..model.trained import TrainedModel
from ..world import default_catalogue


@dataclass
class LatentAnalysis:
    components: np.ndarray  # (k, slow) principal axes
    contribution: np.ndarray  # (k,) explained variance ratio of each
    training_points: np.ndarray  # (sequences, k)
    training: list[dict[str, Any]]  # ingredient, amount, tool per training sequence
    separability: np.ndarray  # (k,) tool separability of each component
    found_points: np.ndarray  # (trials, k)
    found: list[dict[str, Any]]  # ingredient, amount, seed, tool taken, right tool per found Cs(0)

    @property
    def tool_component(self) -> int:
        """Index (0-based) of the component that separates the tool best."""
        return int(np.argmax(self.separability))

    def to_dict(self) -> dict[str, Any]:
        return {
            "contribution": [round(float(v), 6) for v in self.contribution],
            "tool_separability": [round(float(v), 6) for v in self.separability],
            "tool_component": self.tool_component + 1,
            "training": [{**info, "pc": [round(float(v), 6) for v in point]}
                         for info, point in zip(self.training, self.training_points)],
            "found": [{**info, "pc": [round(float(v), 6) for v in point]}
                      for info, point in zip(self.found, self.found_points)],
        }


def threshold_separability(values: np.ndarray, labels: np.ndarray) -> float:
    """Accuracy of the best single threshold (either orientation) splitting ``labels`` by ``values``."""
    order = np.argsort(values)
    sorted_labels = labels[order].astype(bool)
    n = len(values)
    # predicting "True above the cut" after each prefix; both orientations
    true_above = np.concatenate([[sorted_labels.sum()], sorted_labels.sum() - np.cumsum(sorted_labels)])
    false_below = np.concatenate([[0], np.cumsum(~sorted_labels)])
    correct = true_above + false_below
    return float(max(correct.max(), (n - correct).max()) / n)


def found_latents(study: Path, condition: str = "fast") -> tuple[np.ndarray, list[dict[str, Any]]]:
    """Cs(0) and facts of every valid trial recorded under ``study/condition``."""
    points, facts = [], []
    for path in finished_files(study / condition, "*.json"):
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if record.get("status") != "valid":
            continue
        points.append(record["slow_state"])
        facts.append({"ingredient": record["ingredient"], "amount": record["amount"], "seed": record["seed"],
                      "tool_taken": record["first_tool"], "right_tool": record["stages"]["right_tool"],
                      "success": bool(record["stages"]["success"])})
    return np.array(points, dtype=float).reshape(len(points), -1), facts


def analyse(model: TrainedModel, study: Path | None = None, condition: str = "fast",
            ingredients_file: str | None = None, components: int = 4) -> LatentAnalysis:
    table = model.initial_slow_states().detach().cpu().numpy().astype(float)
    catalogue = default_catalogue(ingredients_file)
    training = [{"ingredient": c.ingredient, "amount": c.amount,
                 "tool": catalogue[c.ingredient].best_tool if c.ingredient in catalogue else "unknown"}
                for c in model.latent_codes]
    k = min(components, table.shape[0], table.shape[1])
    pca = PCA(n_components=k).fit(table)
    labels = np.array([t["tool"] == "ladle" for t in training])
    points = pca.transform(table)
    separability = np.array([threshold_separability(points[:, i], labels) for i in range(k)])
    found_points, found = (np.zeros((0, k)), []) if study is None else found_latents(study, condition)
    if len(found):
        found_points = pca.transform(found_points)
    return LatentAnalysis(pca.components_, pca.explained_variance_ratio_, points, training, separability,
                          found_points, found)


def plot(analysis: LatentAnalysis, path: Path) -> Path:
    """Fig. 6-like: training Cs(0) coloured by ingredient, filled by amount; found ones numbered."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tool_pc = analysis.tool_component
    other = [i for i in range(len(analysis.contribution)) if i != tool_pc][:2]
    pairs = [(other[0], tool_pc)] + ([(tool_pc, other[1])] if len(other) > 1 else [])
    figure, axes = plt.subplots(1, len(pairs), figsize=(6.2 * len(pairs), 5.2), squeeze=False)
    names = sorted({t["ingredient"] for t in analysis.training})
    colours = {name: plt.cm.tab10(i % 10) for i, name in enumerate(names)}
    for ax, (a, b) in zip(axes[0], pairs):
        for name in names:
            amounts = sorted({t["amount"] for t in analysis.training if t["ingredient"] == name})
            for j, amount in enumerate(amounts):
                rows = [i for i, t in enumerate(analysis.training) if t["ingredient"] == name and t["amount"] == amount]
                filled = j == len(amounts) - 1
                ax.scatter(analysis.training_points[rows, a], analysis.training_points[rows, b], s=46,
                           color=colours[name] if filled else "none", edgecolors=colours[name], linewidths=1.5,
                           label=f"{name} {amount:g}")
        for number, (info, point) in enumerate(zip(analysis.found, analysis.found_points), start=1):
            ax.scatter(point[a], point[b], marker="x", color="black", s=30)
            ax.annotate(str(number), (point[a], point[b]), fontsize=7, xytext=(3, 3), textcoords="offset points")
        ax.set_xlabel(f"PC{a + 1} ({100 * analysis.contribution[a]:.1f} %)")
        ax.set_ylabel(f"PC{b + 1} ({100 * analysis.contribution[b]:.1f} %)")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, ncol=2, loc="best")
    figure.suptitle(f"Cs(0) PCA: tool separated on PC{tool_pc + 1} "
                    f"(threshold accuracy {analysis.separability[tool_pc]:.2f}); x = Cs(0) found in trials")
    figure.tight_layout()
    with atomic_path(path) as tmp:
        figure.savefig(tmp, dpi=120)
    plt.close(figure)
    return path


def write_latent_experiment(model: TrainedModel, out: Path, study: Path | None = None, condition: str = "fast",
                            ingredients_file: str | None = None) -> LatentAnalysis:
    analysis = analyse(model, study, condition, ingredients_file)
    out.mkdir(parents=True, exist_ok=True)
    document = analysis.to_dict()
    document["found_legend"] = {str(i): f"{f['ingredient']} {f['amount']:g} seed {f['seed']} (took {f['tool_taken']})"
                                for i, f in enumerate(analysis.found, start=1)}
    with atomic_path(out / "latent.json") as tmp:
        tmp.write_text(json.dumps(document, indent=2))
    plot(analysis, out / "latent_pca.png")
    return analysis
