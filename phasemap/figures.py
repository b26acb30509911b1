"""Figures 9, 10, 13 and 14 of the paper, and the plug map over (lam, C), drawn from a cube only
(sweeps.cube).

Figs. 9, 10, 13, 14 are drawn for every leak-off slice C of the cube, each titled with its C:
fig13.png for the C = 0 slice (or the cube's only slice), fig13_C0.1.png for C = 0.1, and so
on. The plug map (fig_plugmap_Phi0.2.png, one per Phi of the cube) shows what every ray ends
in over (lam, C) at one Phi: entry, mid or tip plug, no plug, leak-off arrest.
Every figure is deterministic: the Agg backend, one fixed style, no timestamps in the files.
The plane of figs. 9, 10, 13 is (l/L_k, l/L_a), log-log; a run follows a ray of slope lam
(eq. 3.15). The paper's regions are outlined as it draws them: O (grey, l/L_k <= 1/32),
H (blue, l/L_a <= 1.875), S (red, lam >= 60).
"""
from pathlib import Path

import numpy as np

from sweeps.cube import decode, switch_sides
from sweeps.rays import JAM_MECHANISMS

from .regimes import H_THRESHOLD, O_THRESHOLD, S_LAMBDA

STYLE = {"font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "legend.fontsize": 7,
         "figure.dpi": 100, "savefig.dpi": 150, "font.family": "DejaVu Sans",
         "svg.hashsalt": "phasemap", "pdf.compression": 6}
STATE_COLOURS = {"H": "#9ecae1", "transport": "#fdd49e", "entry_plugged": "#31a354",
                 "tip_plugged": "#d7301f", "O": "#bdbdbd", "mid_plugged": "#756bb1",
                 "leakoff_arrested": "#8c510a"}
STATE_LABELS = {"O": "O (static)", "H": "H: particles held at the inlet",
                "transport": "particles transported, no plug yet",
                "entry_plugged": "entry-plugged", "tip_plugged": "tip-plugged",
                "mid_plugged": "mid-plugged", "leakoff_arrested": "arrested by leak-off (no plug)"}
BASE_STATES = ("O", "H", "transport", "entry_plugged", "tip_plugged")
LEAKOFF_STATES = ("mid_plugged", "leakoff_arrested")
# what a ray ends in (the cube's `plug`), the plug map's colours: one per kind
PLUG_COLOURS = {"entry": "#31a354", "mid": "#756bb1", "tip": "#d7301f", "none": "#fdd49e",
                "leakoff_arrest": "#8c510a", "failed": "#000000", "not_run": "#ffffff"}
PLUG_LABELS = {"entry": "entry plug", "mid": "mid plug", "tip": "tip plug", "none": "no plug",
               "leakoff_arrest": "leak-off arrest (no plug)", "failed": "run failed",
               "not_run": "not run"}
FIGURES = ("9", "10", "13", "14", "plugmap")
PER_C = ("9", "10", "13", "14")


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


def _ctag(ds):
    """', C = 0.1': the leak-off slice of a sliced cube, for titles ('' for a whole cube)."""
    return rf", $\mathcal{{C}}$ = {float(ds['C']):g}" if "C" in ds.coords and ds["C"].ndim == 0 else ""


def state_legend(ds):
    """The (state, label, colour) entries of the state legend: the paper's five states, and
    mid-plugged and leak-off-arrested when the cube has leak-off (attribute has_leakoff, set
    by `draw` on each slice, or a C > 0) or shows them."""
    codes = decode(ds["state"])
    seen = {codes[int(c)] for c in np.unique(ds["state"].values)}
    leak = bool(ds.attrs.get("has_leakoff", (np.atleast_1d(ds["C"].values) > 0).any()
                             if "C" in ds.coords else False))
    names = list(BASE_STATES) + (list(LEAKOFF_STATES) if leak or seen & set(LEAKOFF_STATES) else [])
    return [(k, STATE_LABELS[k], STATE_COLOURS[k]) for k in names]


def plug_legend():
    """The (kind, label, colour) entries of the plug map's legend: every kind a ray can end in
    (sweeps.rays.PLUG_CODES), shown whether or not the cube has it."""
    from sweeps.rays import PLUG_CODES
    order = ("entry", "mid", "tip", "none", "leakoff_arrest", "failed", "not_run")
    assert set(order) == set(PLUG_CODES), "a plug code without a colour"
    return [(k, PLUG_LABELS[k], PLUG_COLOURS[k]) for k in order]


def _nearest_Phi(ds, Phi):
    P = ds["Phi"].values
    return float(P[np.argmin(np.abs(P - Phi))])


def switch_label(ds):
    """The switch the cube's lam_c marks, small lam -> large lam (sweeps.cube.switch_sides)."""
    return r"{} $\to$ {}".format(*switch_sides(ds))


def _lambda_c(ds, Phi):
    """lam_c at Phi on a C slice (None if not bisected there or none found)."""
    if "Phi_c" not in ds.coords:
        return None
    i = np.nonzero(np.isclose(ds["Phi_c"].values, Phi))[0]
    if not i.size:
        return None
    v = float(np.atleast_1d(ds["lambda_c"].values[i[0]])[0])
    return None if np.isnan(v) else v


def fig9(ds, out, Phi=0.2, name="fig9"):
    """Particle migration ratio l_p/l over the plane at Phi = 0.2, with a few rays."""
    plt = _plt()
    with plt.rc_context(STYLE):
        P = _nearest_Phi(ds, Phi)
        fig, ax = plt.subplots(figsize=(5.2, 4.2))
        xlim, ylim = _axes(ax, ds, titled(ds, rf"Fig. 9: particle migration $l_p/l$, "
                                          rf"$\bar\phi_0$ = {P:g}" + _ctag(ds)))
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
        paths = _save(fig, out, name)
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
        handles = [Line2D([], [], ls="none", marker="s", color=c, label=lab)
                   for _, lab, c in state_legend(ds)]
        if lc is not None:
            handles.append(Line2D([], [], color="k", lw=1.4,
                                  label=rf"$\lambda_c$ = {lc:.3g} ({switch_label(ds)})"))
        ax.legend(handles=handles, loc="lower right", frameon=True)


def fig10(ds, out, Phi=0.2, name="fig10"):
    """Where entry and tip plugs form at Phi = 0.2, the transporting region, lam_c."""
    plt = _plt()
    with plt.rc_context(STYLE):
        P = _nearest_Phi(ds, Phi)
        fig, ax = plt.subplots(figsize=(5.2, 4.2))
        _state_panel(ax, ds, P, titled(ds, rf"Fig. 10: entry- and tip-plugging, "
                                           rf"$\bar\phi_0$ = {P:g}" + _ctag(ds)))
        fig.tight_layout()
        paths = _save(fig, out, name)
        plt.close(fig)
    return paths


def fig13(ds, out, Phis=(0.1, 0.2, 0.4, 0.6), name="fig13"):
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
            for code, cname in codes.items():
                m = s == code
                if cname == "not_run" or not m.any():
                    continue
                ax.scatter(np.log10(x[m]), np.log10(y[m]), np.full(m.sum(), P), s=4,
                           color=STATE_COLOURS[cname], depthshade=False)
        ax.set_xlabel(r"log$_{10}$ $l/L_k$")
        ax.set_ylabel(r"log$_{10}$ $l/L_a$")
        ax.set_zlabel(r"$\bar\phi_0$")
        ax.set_title(r"(e) $\bar\phi_0$ as the third axis")
        ax.view_init(elev=22, azim=-60)
        fig.suptitle(titled(ds, "Fig. 13: distribution of entry- and tip-plugging as the "
                            "injected concentration varies" + _ctag(ds)))
        fig.tight_layout()
        paths = _save(fig, out, name)
        plt.close(fig)
    return paths


def fig14(ds, out, name="fig14"):
    """lam_c against Phi with error bars (bracket and resolution) and the lam = 60 line."""
    plt = _plt()
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(4.8, 3.8))
        ax.set_yscale("log")
        ax.set_xlabel(r"$\bar\phi_0$")
        ax.set_ylabel(r"$\lambda_c$")
        ax.set_title(titled(ds, r"Fig. 14: critical slope $\lambda_c$ against $\bar\phi_0$"
                            + _ctag(ds)))
        ax.axhline(S_LAMBDA, color="tab:red", lw=1, ls="--", label=r"$\lambda$ = 60 (S-regime)")
        ax.set_xlim(0, 1)
        if "Phi_c" in ds.coords:
            oc = decode(ds["bisect_outcome"])
            names = [oc[int(c)] for c in np.atleast_1d(ds["bisect_outcome"].values)]
            P = ds["Phi_c"].values
            lc = np.atleast_1d(ds["lambda_c"].values)
            lo = np.atleast_1d(ds["lambda_c_lo"].values)
            hi = np.atleast_1d(ds["lambda_c_hi"].values)
            err = np.nan_to_num(np.atleast_1d(ds["lambda_c_err"].values), nan=0.0)
            ok = ~np.isnan(lc)
            if ok.any():
                low = lc[ok] - np.minimum(lo[ok], lc[ok] - err[ok])
                up = np.maximum(hi[ok], lc[ok] + err[ok]) - lc[ok]
                ax.errorbar(P[ok], lc[ok], yerr=[low, up], fmt="o-", color="k", ms=4,
                            capsize=3,
                            label=rf"$\lambda_c$ ({switch_label(ds)}; bracket and resolution)")
            miss = [i for i, n in enumerate(names) if n == "no_switch"]
            if miss:
                ax.vlines(P[miss], ds["lam_searched_min"].values[miss], ds["lam_searched_max"].values[miss],
                          colors="0.6", lw=3, alpha=0.6,
                          label="no entry/tip switch: the range searched")
        # the paper's statements (§6.3): 2.50 < lam_c(0.2) < 4.00 (table 5 and fig. 12), and
        # lam_c >= 60 at Phi = 0.6 (entry plugs cover the whole H-S regime); no leak-off there
        ax.vlines([0.2], 2.5, 4.0, colors="tab:orange", lw=5, label="paper (no leak-off): 2.50 < $\\lambda_c$ < 4.00")
        ax.plot([0.6], [60.0], marker="^", color="tab:orange", ls="none", ms=7,
                label="paper (no leak-off): $\\lambda_c \\geq$ 60 at 0.6")
        ax.set_ylim(1e-2, 1e4)
        ax.legend(loc="upper left", fontsize=6)
        fig.tight_layout()
        paths = _save(fig, out, name)
        plt.close(fig)
    return paths


MECHANISM_LETTERS = {m: m[0].upper() for m in JAM_MECHANISMS}     # S, B, F


def mechanism_marks(ds, P):
    """(lam, row of C, letter) for every jammed ray of the cube at Phi = P: what holds its
    particles (solver.simulate.jam_mechanism); [] for a cube from before it was recorded."""
    if "jam_mechanism" not in ds:
        return []
    jam = decode(ds["jam_mechanism"])
    J = ds["jam_mechanism"].sel(Phi=P).values
    return [(float(lam), c, MECHANISM_LETTERS[jam[int(J[c, j])]])
            for c in range(ds["C"].size) for j, lam in enumerate(ds["lam"].values)
            if jam[int(J[c, j])] in MECHANISM_LETTERS]


def plugmap(ds, out, Phi, name=None):
    """What every ray ends in over (lam, C) at one Phi: entry / mid / tip plug, no plug, leak-off
    arrest (and failed / not run), one cell per ray, a jam's cell lettered by what holds its
    particles (`mechanism_marks`); lam_c(Phi, C) where it was bisected. C is
    drawn as evenly spaced rows labelled with their values (C = 0 has no place on a log axis)."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch
    plt = _plt()
    P = _nearest_Phi(ds, Phi)
    name = name or f"fig_plugmap_Phi{P:g}"
    codes = decode(ds["plug"])
    entries = plug_legend()
    index = {k: i for i, (k, _, _) in enumerate(entries)}
    grid = np.vectorize(lambda c: index[codes[int(c)]])(ds["plug"].sel(Phi=P).values)  # (C, lam)
    lams, Cs = ds["lam"].values, ds["C"].values
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(6.4, 1.6 + 0.45 * Cs.size))
        lx = np.log10(lams)
        mid = 0.5 * (lx[1:] + lx[:-1])
        half = 0.5 * (lx[1] - lx[0]) if lx.size > 1 else 0.5
        last = lx[-1] - mid[-1] if mid.size else half
        xe = 10.0 ** np.concatenate([[lx[0] - half], mid, [lx[-1] + last]])   # cell edges
        ye = np.arange(Cs.size + 1) - 0.5
        ax.pcolormesh(xe, ye, grid, cmap=ListedColormap([c for _, _, c in entries]),
                      vmin=-0.5, vmax=len(entries) - 0.5, edgecolors="0.85", linewidth=0.5)
        ax.set_xscale("log")
        marks = mechanism_marks(ds, P)
        for lam, row, letter in marks:          # above the centre, where lam_c's marker sits
            ax.text(lam, row + 0.27, letter, ha="center", va="center", fontsize=7, color="k")
        ax.set_yticks(np.arange(Cs.size), [f"{c:g}" for c in Cs])
        ax.set_xlabel(r"$\lambda = K^2/A$")
        ax.set_ylabel(r"leak-off number $\mathcal{C} = C_0/K_0^2$")
        ax.set_title(rf"Plug map over ($\lambda$, $\mathcal{{C}}$), $\bar\phi_0$ = {P:g}")
        handles = [Patch(facecolor=c, edgecolor="0.5", label=lab) for _, lab, c in entries]
        if marks:
            handles.append(Patch(facecolor="none", edgecolor="none",
                                 label="S / B / F: the jam stranded (w $\\leq$ 6a),\n"
                                       "bridging (6a-8a) or free (w $\\geq$ 8a)"))
        if "Phi_c" in ds.coords and np.isclose(ds["Phi_c"].values, P).any():
            i = int(np.nonzero(np.isclose(ds["Phi_c"].values, P))[0][0])
            lc = ds["lambda_c"].values[i]
            ok = ~np.isnan(lc)
            if ok.any():
                rows = np.arange(Cs.size)[ok]
                lo, hi = ds["lambda_c_lo"].values[i][ok], ds["lambda_c_hi"].values[i][ok]
                ax.errorbar(lc[ok], rows, xerr=[lc[ok] - lo, hi - lc[ok]], fmt="D", color="k",
                            ms=4, capsize=3)
                from matplotlib.lines import Line2D
                handles.append(Line2D([], [], ls="none", marker="D", color="k",
                                      label=rf"$\lambda_c$ ({switch_label(ds)})"))
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=True)
        fig.tight_layout()
        paths = _save(fig, out, name)
        plt.close(fig)
    return paths


def slice_suffix(ds, c):
    """'' for the C = 0 slice or a cube's only slice, else '_C<value>' (fig13_C0.1)."""
    C = float(ds["C"].values[c])
    return "" if C == 0.0 or ds["C"].size == 1 else f"_C{C:g}"


def draw(ds, out, which=None):
    """Draw the named figures from the cube ds into out (figs. 9, 10, 13, 14 for every C slice,
    the plug map for every Phi); returns the paths written. Default: figs. 9, 10, 13, 14, and
    the plug map when the cube has more than one C (a one-row map says nothing more)."""
    if which is None:
        which = FIGURES if ds["C"].size > 1 else PER_C
    fns = {"9": fig9, "10": fig10, "13": fig13, "14": fig14}
    leak = bool((ds["C"].values > 0).any())
    paths = []
    for c in range(ds["C"].size):
        sub = ds.isel(C=c).assign_attrs(has_leakoff=int(leak))
        for w in which:
            if w in PER_C:
                paths += fns[w](sub, out, name=f"fig{w}{slice_suffix(ds, c)}")
    if "plugmap" in which:
        for P in ds["Phi"].values:
            paths += plugmap(ds, out, float(P))
    return paths
