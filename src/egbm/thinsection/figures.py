"""Figures of the microcrack statistics: paper Figure 7 and a rose diagram."""

from __future__ import annotations

import numpy as np
from scipy import stats

from egbm import minerals
from egbm.plots.theme import use_theme
from egbm.thinsection.orientation import centre_on

use_theme()  # the project's one figure theme (seaborn), before anything is drawn


def figure7(lengths_m, angles_deg, block: dict, mineral: str):
    """Paper Figure 7 for one mineral: length and orientation histograms with the fitted PDFs
    (top) and their probability plots (bottom).

    Parameters
    ----------
    lengths_m, angles_deg : (N,) ndarray
        Trace lengths [m] and orientations [deg].
    block : dict
        The mineral's ``stats.json`` block (``length`` and ``orientation`` fits).
    mineral : str
        Mineral name, for titles.
    """
    import matplotlib.pyplot as plt

    lengths_mm = np.asarray(lengths_m) * 1e3
    fits = block["length"]["models"]
    orient = block["orientation"]
    fig, axes = plt.subplots(2, 2, figsize=(10, 8))
    label = minerals.LABELS[mineral]

    ax = axes[0, 0]
    upper = np.quantile(lengths_mm, 0.995)
    ax.hist(lengths_mm, bins=40, range=(0, upper), density=True, color="0.8", edgecolor="0.4",
            label=f"traces (n = {lengths_mm.size})")
    x = np.linspace(upper / 400, upper, 400)
    ln = fits["lognormal"]
    ax.plot(x, stats.lognorm(ln["sigma"], scale=np.exp(ln["mu"]) * 1e3).pdf(x), "k-", lw=2,
            label=f"lognormal μ={ln['mu']:.2f}, σ={ln['sigma']:.2f} (ln m)")
    ex = fits["exponential"]
    ax.plot(x, stats.expon(scale=ex["scale_m"] * 1e3).pdf(x), "--", color="tab:blue",
            label="exponential")
    wb = fits["weibull"]
    ax.plot(x, stats.weibull_min(wb["shape"], scale=wb["scale_m"] * 1e3).pdf(x), ":",
            color="tab:green", label="Weibull")
    pl = fits["power_law"]
    if "error" not in pl:
        xmin = pl["xmin_m"] * 1e3
        xt = x[x >= xmin]
        frac = pl["tail_fraction"]
        ax.plot(xt, frac * (pl["alpha"] - 1) / xmin * (xt / xmin) ** -pl["alpha"], "-.",
                color="tab:red", label=f"power law α={pl['alpha']:.2f} (x ≥ {xmin:.3g} mm)")
    ax.set_xlabel("trace length [mm]")
    ax.set_ylabel("probability density [1/mm]")
    ax.set_title(f"(a) {label}: length (best by AIC: {block['length']['best_by_aic']})")
    ax.legend(fontsize=7)

    ax = axes[0, 1]
    theta = np.mod(np.asarray(angles_deg), 180.0)
    ax.hist(theta, bins=18, range=(0, 180), density=True, color="0.8", edgecolor="0.4")
    t = np.linspace(0, 180, 361)
    nm = orient["normal"]
    dev = centre_on(t, nm["centred_on_deg"])
    mu_dev = centre_on(nm["mu_deg"], nm["centred_on_deg"])
    ax.plot(t, stats.norm(mu_dev, nm["sigma_deg"]).pdf(dev), "k-", lw=2,
            label=f"normal μ={nm['mu_deg']:.1f}°, σ={nm['sigma_deg']:.1f}°")
    vm = orient["von_mises"]
    # density of the axial angle: the doubled angle's von Mises density times d(2θ)/dθ
    ax.plot(t, 2 * np.pi / 180 * stats.vonmises(vm["kappa"], loc=np.radians(2 * vm["mu_deg"]))
            .pdf(np.radians(2 * t)), "--", color="tab:blue",
            label=f"von Mises κ={vm['kappa']:.2f}")
    ax.axvline(orient["circular_mean_deg"], color="tab:red", lw=1,
               label=f"circular mean {orient['circular_mean_deg']:.1f}°")
    ax.set_xlim(0, 180)
    ax.set_xticks(range(0, 181, 30))
    ax.set_xlabel("orientation [deg]")
    ax.set_ylabel("probability density [1/deg]")
    ax.set_title(f"(b) {label}: orientation")
    ax.legend(fontsize=7)

    ax = axes[1, 0]
    stats.probplot(np.log(lengths_m), dist="norm", plot=ax)
    ax.set_title("(c) lognormal probability plot")
    ax.set_xlabel("standard normal quantile")
    ax.set_ylabel("ln(length / 1 m)")

    ax = axes[1, 1]
    stats.probplot(centre_on(theta, nm["centred_on_deg"]) + nm["centred_on_deg"], dist="norm",
                   plot=ax)
    ax.set_title("(d) normal probability plot (centred on the circular mean)")
    ax.set_xlabel("standard normal quantile")
    ax.set_ylabel("orientation [deg]")
    fig.tight_layout()
    return fig


def rose_diagram(angles_deg, lengths_m, block: dict, mineral: str, *, bin_deg: float = 10.0):
    """Axial rose diagram (bins mirrored through 180 degrees), petal area by count."""
    import matplotlib.pyplot as plt

    theta = np.mod(np.asarray(angles_deg), 180.0)
    edges = np.arange(0.0, 180.0 + bin_deg, bin_deg)
    counts, _ = np.histogram(theta, bins=edges)
    radius = np.sqrt(counts / max(counts.max(), 1))  # equal-area petals
    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="polar")
    width = np.radians(bin_deg)
    for offset in (0.0, 180.0):
        ax.bar(np.radians(edges[:-1] + offset), radius, width=width, align="edge",
               color=minerals.COLOURS.get(mineral, "0.5"), edgecolor="k", linewidth=0.5)
    mean = block["orientation"]["circular_mean_deg"]
    for m in (mean, mean + 180.0):
        ax.plot([np.radians(m)] * 2, [0, 1.05], color="tab:red", lw=1.5)
    ax.set_theta_zero_location("E")
    ax.set_theta_direction(1)
    ax.set_yticklabels([])
    ax.set_title(f"{minerals.LABELS[mineral]}: {theta.size} traces, "
                 f"circular mean {mean:.1f}°", fontsize=9)
    return fig
