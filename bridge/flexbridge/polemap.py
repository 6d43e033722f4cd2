"""`python -m flexbridge.polemap OUT.png`: the pole map of `flexsim modes --control`, open loop
against closed loop, from {"open": [...], "closed": [...], "dt_s": ..., "title": ...} on stdin
(poles as flexsim writes them: re, im in 1/s, label)."""

import cmath
import json
import sys
from typing import Any, Dict, List


def draw(doc: Dict[str, Any], png: str) -> None:
    """The s-plane near the rigid and flexible modes, and every pole in the z-plane of the law's frame."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dt = float(doc["dt_s"])
    styles = {"open": dict(marker="x", color="tab:red", s=40),
              "closed": dict(marker="o", facecolors="none", edgecolors="tab:blue", s=40)}

    def modes(poles: List[Dict[str, Any]]) -> List[Dict[str, Any]]:
        return [p for p in poles if p["label"] not in ("lag", "actuator", "filter")]

    fig, (s_ax, z_ax) = plt.subplots(1, 2, figsize=(13, 5.8))
    for key, style in styles.items():
        ps = modes(doc[key])
        s_ax.scatter([p["re"] for p in ps], [p["im"] for p in ps], label=f"{key} loop", **style)
        zs = [cmath.exp(complex(p["re"], p["im"]) * dt) for p in doc[key]]
        z_ax.scatter([z.real for z in zs], [z.imag for z in zs], label=f"{key} loop", **style)
    s_ax.axvline(0.0, color="k", lw=0.8)
    s_ax.set_xlabel("real part (1/s)")
    s_ax.set_ylabel("imaginary part (rad/s)")
    s_ax.set_title("rigid and flexible modes (s-plane)")
    circle = [cmath.exp(1j * cmath.pi * k / 180) for k in range(361)]
    z_ax.plot([c.real for c in circle], [c.imag for c in circle], color="k", lw=0.8)
    z_ax.set_aspect("equal")
    z_ax.set_xlabel("real part")
    z_ax.set_ylabel("imaginary part")
    z_ax.set_title(f"every pole, lags, actuators and filter included (z-plane, {1 / dt:.0f} Hz)")
    for ax in (s_ax, z_ax):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left")
    fig.suptitle(doc.get("title", ""))
    fig.tight_layout()
    fig.savefig(png, dpi=110)


def main() -> None:
    draw(json.load(sys.stdin), sys.argv[1])


if __name__ == "__main__":
    main()
