"""Figures of the evaluation: the confusion matrix and the per-node detector curves (PNG, Agg)."""

import os

import numpy as np

__all__ = ["figures", "fmt_percent"]


def fmt_percent(v):
    return "–" if v is None else f"{100 * v:.2f} %"


def figures(out_dir, m, ac, curves, det):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs = {}
    conf = ac["confusion"]
    M = np.array(conf["matrix"], dtype=float)
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    if M.size:
        norm = M / np.maximum(M.sum(1, keepdims=True), 1)
        ax.imshow(norm, cmap="Blues", vmin=0, vmax=1)
        for i in range(M.shape[0]):
            for j in range(M.shape[1]):
                ax.text(j, i, f"{int(M[i, j])}", ha="center", va="center",
                        color="white" if norm[i, j] > 0.5 else "black")
    ax.set_xticks(range(len(conf["cols_pred"])), conf["cols_pred"])
    ax.set_yticks(range(len(conf["rows_true"])), conf["rows_true"])
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    acc = ac["accuracy"]
    ax.set_title(f"{m}: classification of TP detections (acc {fmt_percent(acc)})")
    fig.tight_layout()
    path = os.path.join(out_dir, f"confusion_{m}.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    figs["confusion"] = os.path.basename(path)

    nodes = sorted({c["node"] for c in curves})
    if nodes:
        fig, axes = plt.subplots(len(nodes), 1, figsize=(8, 2.2 * len(nodes)), squeeze=False)
        for ax, node in zip(axes[:, 0], nodes):
            mine = [c for c in curves if c["node"] == node]
            nom = [c for c in mine if not c["onsets"]][:6]
            ano = [c for c in mine if c["onsets"]][:4]
            for c in nom:
                ax.plot(c["t"], c["g"], color="tab:blue", lw=0.7, alpha=0.7)
            for c in ano:
                ax.plot(c["t"], c["g"], color="tab:red", lw=0.8)
                for o in c["onsets"]:
                    ax.axvline(o, color="tab:red", ls=":", lw=0.8)
            ax.axhline(det.threshold(node), color="k", ls="--", lw=0.8)
            allg = np.concatenate([c["g"][5:] for c in nom + ano if len(c["g"]) > 5] or [np.zeros(1)])
            allg = allg[np.isfinite(allg)]
            if len(allg):
                lo = min(np.percentile(allg, 0.5), det.threshold(node))
                hi = np.percentile(allg, 99.9)
                ax.set_ylim(lo - 0.1 * (hi - lo + 1e-9), hi + 0.1 * (hi - lo + 1e-9))
            ax.set_ylabel(f"node {node}")
        axes[0, 0].set_title(f"{m}: " + ("force norm (N)" if det.bundle is None else "forward gradient ∇L")
                             + " — blue nominal, red anomalous (dotted: onset), dashed: threshold")
        axes[-1, 0].set_xlabel("time in node execution (s)")
        fig.tight_layout()
        path = os.path.join(out_dir, f"curves_{m}.png")
        fig.savefig(path, dpi=90)
        plt.close(fig)
        figs["curves"] = os.path.basename(path)
    return figs


_figures = figures
