"""Draw the README's figure, book/_static/readme.png, from the book's protocols (book/protocols.py).

Left: |K - K*| against iteration for the four update rules on the pendulum
(the reconstruction's first start, Armijo line search). Right: the time of one
exact Hessian against n, the paper's Kronecker form against lqrlib's
structured form (one thread, medians of three).

    PYTHONPATH=. .venv/bin/python bench/readme_figure.py
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "book"))
import protocols

OUT = ROOT / "book" / "_static" / "readme.png"


def main():
    torch.set_num_threads(1)
    pend = protocols.pendulum_four_rules(starts=1)
    kron = protocols.hessian_assembly_timing([8, 16, 24, 32, 48], backends=("kronecker",), family="stable")
    struct = protocols.hessian_assembly_timing([8, 16, 32, 64, 128, 256, 512], backends=("structured",),
                                               family="stable")

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for rule, hs in pend.histories.items():
        ax1.semilogy(hs[0].error, ".-", label=rule.replace("_", "-"))
    ax1.set_xscale("symlog", linthresh=10)
    ax1.set_xlabel("iteration")
    ax1.set_ylabel(r"$\|K - K^\star\|_F$")
    ax1.set_title("Inverted pendulum, Armijo line search")
    ax1.legend()
    ax2.loglog(kron.sizes, kron.seconds["kronecker"], "o-", label="paper's Kronecker form")
    ax2.loglog(struct.sizes, struct.seconds["structured"], "s-", label="lqrlib structured")
    ax2.set_xlabel("state dimension n (m = 1)")
    ax2.set_ylabel("one exact Hessian [s]")
    ax2.set_title("Cost of the exact Hessian")
    ax2.legend()
    fig.tight_layout()
    fig.savefig(OUT, dpi=110)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
