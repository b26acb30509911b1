"""Figures 9, 10, 13 and 14 of the paper, drawn from a cube only (sweeps.cube).

Every figure is deterministic: the Agg backend, one fixed style, no timestamps in the files.
The plane of figs. 9, 10, 13 is (l/L_k, l/L_a), log-log; a run follows a ray of slope lam
(eq. 3.15). The paper's regions are outlined as it draws them: O (grey, l/L_k <= 1/32),
H (blue, l/L_a <= 1.875), S (red, lam >= 60).
"""
from pathlib import Path

import numpy as np

from sweeps.cube import decode

from .regimes import H_THRESHOLD, O_THRESHOLD, S_LAMBDA

STYLE = {"font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "legend.fontsize": 7,
         "figure.dpi": 100, "savefig.dpi": 150, "font.family": "DejaVu Sans",
         "svg.hashsalt": "phasemap", "pdf.compression": 6}
STATE_COLOURS = {"H": "#9ecae1", "transport": "#fdd49e", "entry_plugged": "#31a354",
                 "tip_plugged": "#d7301f", "O": "#bdbdbd", "mid_plugged": "#756bb1"}
STATE_LABELS = {"O": "O (static)", "H": "H: particles held at the inlet",
                "transport": "particles transported, no plug yet",
                "entry_plugged": "entry-plugged", "tip_plugged": "tip-plugged",
                "mid_plugged": "mid-plugged"}
FIGURES = ("9", "10", "13", "14")


PAPER_LABEL = "paper scheme (diagnostic)"


def titled(ds, text):
    """A figure's title, with a second line saying "paper scheme (diagnostic)" when the cube
    came from the paper scheme (its attribute `scheme`), so that no such figure is mistaken for
    the converged model's."""
    return text + ("\n" + PAPER_LABEL if ds.attrs.get("scheme") == "paper" else "")


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _extent(ds):
    x = ds["l_over_Lk"].values
    y = ds["l_over_La"].values
    return (x.min() / 1.5, x.max() * 1.5), (max(y.min() / 1.5, 1e-3), y.max() * 1.5)


def _regions(ax, xlim, ylim):
    """The paper's O, H and S regions as wireframes (fig. 9)."""
    x0, x1 = xlim
    y0, y1 = ylim
    ax.fill_between([x0, O_THRESHOLD], y0, y1, color="0.5", alpha=0.15, lw=0)
    ax.plot([O_THRESHOLD, O_THRESHOLD], [y0, y1], color="0.4", lw=1.0)
    ax.plot([O_THRESHOLD, x1], [H_THRESHOLD, H_THRESHOLD], color="tab:blue", lw=1.2)
    xs = np.geomspace(O_THRESHOLD, x1, 50)
    ax.plot(xs, np.minimum(S_LAMBDA * xs, y1), color="tab:red", lw=1.2)
    ax.text(O_THRESHOLD * 0.85, y1 / 2.5, "O", ha="right", color="0.3")
    ax.text(x1 / 1.6, H_THRESHOLD / 2.2, "H", ha="right", color="tab:blue")
    ax.text(O_THRESHOLD * 1.5, min(S_LAMBDA * O_THRESHOLD * 6, y1 / 2), "S", color="tab:red")


def _axes(ax, ds, title):
    xlim, ylim = _extent(ds)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(xlim)
    ax.set_ylim(ylim)
    ax.set_xlabel(r"$l/L_k$")
    ax.set_ylabel(r"$l/L_a$")
    ax.set_title(title)
    _regions(ax, xlim, ylim)
    return xlim, ylim


def _points(ds, Phi, var):
    """(x, y, value) of every reached sample at this Phi."""
    sub = ds.sel(Phi=Phi)
    x = np.broadcast_to(ds["l_over_Lk"].values[None, :], ds["l_over_La"].shape)
    y = ds["l_over_La"].values
    v = sub[var].values
    ok = sub["state"].values != 0
    return x[ok], y[ok], v[ok]


def _save(fig, out, name):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext, meta in (("png", {"Software": None}), ("pdf", {"CreationDate": None, "Producer": None,
                                                            "Creator": None})):
        p = out / f"{name}.{ext}"
        fig.savefig(p, metadata=meta)
        paths.append(p)
    return paths


def _nearest_Phi(ds, Phi):
    P = ds["Phi"].values
    return float(P[np.argmin(np.abs(P - Phi))])


def _lambda_c(ds, Phi):
    if "Phi_c" not in ds.coords:
        return None
    i = np.nonzero(np.isclose(ds["Phi_c"].values, Phi))[0]
    if not i.size:
        return None
    v = float(ds["lambda_c"].values[i[0]])
    return None if np.isnan(v) else v


def fig9(ds, out, Phi=0.2):
    """Particle migration ratio l_p/l over the plane at Phi = 0.2, with a few rays."""
    plt = _plt()
    with plt.rc_context(STYLE):
        P = _nearest_Phi(ds, Phi)
        fig, ax = plt.subplots(figsize=(5.2, 4.2))
        xlim, ylim = _axes(ax, ds, titled(ds, rf"Fig. 9: particle migration $l_p/l$, "
                                          rf"$\bar\phi_0$ = {P:g}"))
        x, y, v = _points(ds, P, "lp_over_l")
        v = np.nan_to_num(v, nan=0.0)
        if x.size:
            sc = ax.scatter(x, y, c=v, s=9, marker="s", cmap="viridis", vmin=0, vmax=1, lw=0)
            fig.colorbar(sc, ax=ax, label=r"$l_p/l$")
        lams = ds["lam"].values
        for lam in lams[np.linspace(0, lams.size - 1, min(4, lams.size)).astype(int)]:
            xs = np.geomspace(*xlim, 20)
            ax.plot(xs, lam * xs, "k--", lw=0.7)
            ax.text(xlim[1] / 1.3, min(lam * xlim[1] / 1.3, ylim[1] / 1.2),
                    rf"$\lambda$={lam:.3g}", fontsize=6, ha="right", va="bottom")
        fig.tight_layout()
        paths = _save(fig, out, "fig9")
        plt.close(fig)
    return paths


def _state_panel(ax, ds, P, title, legend=True):
    codes = decode(ds["state"])
    xlim, ylim = _axes(ax, ds, title)
    x, y, s = _points(ds, P, "state")
    for code, name in codes.items():
        m = s == code
        if name == "not_run" or not m.any():
            continue
        ax.scatter(x[m], y[m], s=10, marker="s", color=STATE_COLOURS[name], lw=0)
    lc = _lambda_c(ds, P)
    xs = np.geomspace(*xlim, 20)
    if lc is not None:
        ax.plot(xs, lc * xs, color="k", lw=1.4)
    else:
        ax.text(0.14, 0.97, r"no $\lambda_c$: no entry/tip switch found", transform=ax.transAxes,
                va="top", fontsize=7)
    if legend:                           # every state, so that one legend serves all panels
        from matplotlib.lines import Line2D
        names = ["O", "H", "transport", "entry_plugged", "tip_plugged"]
        names += ["mid_plugged"] if "mid_plugged" in {codes[int(c)] for c in
                                                      np.unique(ds["state"].values)} else []
        handles = [Line2D([], [], ls="none", marker="s", color=STATE_COLOURS[k], label=STATE_LABELS[k])
                   for k in names]
        if lc is not None:
            handles.append(Line2D([], [], color="k", lw=1.4, label=rf"$\lambda_c$ = {lc:.3g}"))
        ax.legend(handles=handles, loc="lower right", frameon=True)


def fig10(ds, out, Phi=0.2):
    """Where entry and tip plugs form at Phi = 0.2, the transporting region, lam_c."""
    plt = _plt()
    with plt.rc_context(STYLE):
        P = _nearest_Phi(ds, Phi)
        fig, ax = plt.subplots(figsize=(5.2, 4.2))
        _state_panel(ax, ds, P, titled(ds, rf"Fig. 10: entry- and tip-plugging, "
                                           rf"$\bar\phi_0$ = {P:g}"))
        fig.tight_layout()
        paths = _save(fig, out, "fig10")
        plt.close(fig)
    return paths


def fig13(ds, out, Phis=(0.1, 0.2, 0.4, 0.6)):
    """(a-d) the plug-kind map at four Phi; (e) the three-dimensional view with Phi as axis."""
    plt = _plt()
    with plt.rc_context(STYLE):
        fig = plt.figure(figsize=(10, 7.5))
        for k, Phi in enumerate(Phis):
            ax = fig.add_subplot(2, 3, k + 1 if k < 2 else k + 2)
            P = _nearest_Phi(ds, Phi)
            _state_panel(ax, ds, P, f"({'abcd'[k]}) " + rf"$\bar\phi_0$ = {P:g}", legend=k == 0)
        ax = fig.add_subplot(2, 3, 3, projection="3d")
        codes = decode(ds["state"])
        for P in ds["Phi"].values:
            x, y, s = _points(ds, float(P), "state")
            for code, name in codes.items():
                m = s == code
                if name == "not_run" or not m.any():
                    continue
                ax.scatter(np.log10(x[m]), np.log10(y[m]), np.full(m.sum(), P), s=4,
                           color=STATE_COLOURS[name], depthshade=False)
        ax.set_xlabel(r"log$_{10}$ $l/L_k$")
        ax.set_ylabel(r"log$_{10}$ $l/L_a$")
        ax.set_zlabel(r"$\bar\phi_0$")
        ax.set_title(r"(e) $\bar\phi_0$ as the third axis")
        ax.view_init(elev=22, azim=-60)
        fig.suptitle(titled(ds, "Fig. 13: distribution of entry- and tip-plugging as the "
                            "injected concentration varies"))
        fig.tight_layout()
        paths = _save(fig, out, "fig13")
        plt.close(fig)
    return paths


def fig14(ds, out):
    """lam_c against Phi with error bars (bracket and resolution) and the lam = 60 line."""
    plt = _plt()
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(4.8, 3.8))
        ax.set_yscale("log")
        ax.set_xlabel(r"$\bar\phi_0$")
        ax.set_ylabel(r"$\lambda_c$")
        ax.set_title(titled(ds, r"Fig. 14: critical slope $\lambda_c$ against $\bar\phi_0$"))
        ax.axhline(S_LAMBDA, color="tab:red", lw=1, ls="--", label=r"$\lambda$ = 60 (S-regime)")
        ax.set_xlim(0, 1)
        if "Phi_c" in ds.coords:
            P = ds["Phi_c"].values
            lc = ds["lambda_c"].values
            lo, hi = ds["lambda_c_lo"].values, ds["lambda_c_hi"].values
            err = np.nan_to_num(ds["lambda_c_err"].values, nan=0.0)
            ok = ~np.isnan(lc)
            if ok.any():
                low = lc[ok] - np.minimum(lo[ok], lc[ok] - err[ok])
                up = np.maximum(hi[ok], lc[ok] + err[ok]) - lc[ok]
                ax.errorbar(P[ok], lc[ok], yerr=[low, up], fmt="o-", color="k", ms=4,
                            capsize=3, label=r"$\lambda_c$ (bracket and resolution)")
            oc = decode(ds["bisect_outcome"])
            miss = [i for i, c in enumerate(ds["bisect_outcome"].values) if oc[int(c)] == "no_switch"]
            if miss:
                ax.vlines(P[miss], ds["lam_searched_min"].values[miss], ds["lam_searched_max"].values[miss],
                          colors="0.6", lw=3, alpha=0.6,
                          label="no entry/tip switch: the range searched")
        # the paper's statements (§6.3): 2.50 < lam_c(0.2) < 4.00 (table 5 and fig. 12), and
        # lam_c >= 60 at Phi = 0.6 (entry plugs cover the whole H-S regime)
        ax.vlines([0.2], 2.5, 4.0, colors="tab:orange", lw=5, label="paper: 2.50 < $\\lambda_c$ < 4.00")
        ax.plot([0.6], [60.0], marker="^", color="tab:orange", ls="none", ms=7,
                label="paper: $\\lambda_c \\geq$ 60 at 0.6")
        ax.set_ylim(1e-2, 1e4)
        ax.legend(loc="upper left", fontsize=6)
        fig.tight_layout()
        paths = _save(fig, out, "fig14")
        plt.close(fig)
    return paths


def draw(ds, out, which=FIGURES):
    """Draw the named figures from the cube ds into out; returns the paths written."""
    fns = {"9": fig9, "10": fig10, "13": fig13, "14": fig14}
    paths = []
    for w in which:
        paths += fns[w](ds, out)
    return paths
