"""Named parameter sets from the paper's tables, for `phasemap run --case NAME`.

CASES maps a case name to a dict with
    description  one line saying what the case is
    table        the paper table (or figure) it comes from
    params       the values, keyed by the `run` flag they fill (dest names: t_end, l_end, ...),
                 in SI units: E [Pa], nu [-], KIc [Pa m^0.5], mu [Pa s], Pw [Pa], l0 [m],
                 a [m], Phi [-], inlet "pressure" | "rate", Q0 [m^2/s, total into both wings],
                 CL [m/s^0.5], Qmax [m^2/s], t_end [s], l_end [m]; optionally n, dx [m], mesh,
                 start.
Explicit command-line flags override a case's values. Later issues add table4-s, table5-entry,
table5-tip, fig6-mesh here: a new case is one more entry, no code change.
"""
import math

# K_Ic at which a Griffith crack of half-length l0 under net pressure Pw is exactly critical:
# K0 = K'/(Pw l0^1/2) = 4 sqrt 2  <=>  K_Ic = Pw sqrt(pi l0)   (eq. 6.2)
_GRIFFITH_KIC = 1e6 * math.sqrt(math.pi * 5.0)     # 3.963 MPa m^0.5 for Pw = 1 MPa, l0 = 5 m;
# table1-griffith takes 4.0 MPa m^0.5 > this (asserted below), i.e. the O-regime

# table 2's rate-driven KGD with particles, the base of the leak-off screen-out cases
_TABLE2_SLURRY = dict(E=30e9, nu=0.35, KIc=1e6, mu=0.01, Pw=1e6, l0=0.5, a=5e-5, Phi=0.2,
                      inlet="rate", Q0=5e-4, t_end=2000.0)

CASES = {
    "table1-griffith": dict(
        description="static Griffith crack, E=20 GPa, p0=1 MPa, L=5 m: run as a pressure-inlet "
                    "run in the O-regime (K_Ic = 4 MPa m^0.5, so K0 = 5.71 >= 4 sqrt 2); the "
                    "solver returns the Griffith solution without stepping",
        table="Table 1",
        params=dict(E=20e9, nu=0.2, KIc=4.0e6, mu=1e-3, Pw=1e6,
                    l0=5.0, inlet="pressure"),
    ),
    "table2-kgd": dict(
        description="constant-rate KGD validation (clean fluid), Q0=5e-4 m^2/s, K_Ic=1 MPa m^0.5; "
                    "Pw is only a pressure scale here (1 MPa), l0=0.5 m, to t=100 s",
        table="Table 2",
        params=dict(E=30e9, nu=0.35, KIc=1e6, mu=0.01, Pw=1e6, l0=0.5, inlet="rate",
                    Q0=5e-4, t_end=100.0),
    ),
    "table4-h": dict(
        description="pressure-driven clean-fluid fracture in the H-regime, Pw=16 MPa, "
                    "l0=0.1 m, to l=10 m",
        table="Table 4",
        params=dict(E=50e9, nu=0.2, KIc=2.4e6, mu=0.05, Pw=16e6, l0=0.1, inlet="pressure",
                    l_end=10.0),
    ),
    "table5-h": dict(
        description="table 5 parameters without particles (clean fluid), Pw=2 MPa, l0=0.1 m, "
                    "to t=100 s",
        table="Table 5",
        params=dict(E=20e9, nu=0.2, KIc=1.1e6, mu=0.05, Pw=2e6, l0=0.1, inlet="pressure",
                    t_end=100.0),
    ),
    "table4-s": dict(
        description="table 4 with particles, Phi = 0.3, a = 0.4 um (read as the units slip that "
                    "makes fig. 8 an S-regime case, lambda = 176); to t = 0.5 s",
        table="Table 4 / Fig. 8",
        params=dict(E=50e9, nu=0.2, KIc=2.4e6, mu=0.05, Pw=16e6, l0=0.1, a=0.4e-6, Phi=0.3,
                    inlet="pressure", t_end=0.5),
    ),
    "table5-entry": dict(
        description="the paper's entry-plug case, lambda = 2.50, Phi = phibar_0 = 0.2, to 150 s",
        table="Table 5 / Fig. 11",
        params=dict(E=20e9, nu=0.2, KIc=1.1e6, mu=0.05, Pw=2e6, l0=0.1, a=1.183e-4, Phi=0.2,
                    inlet="pressure", t_end=150.0),
    ),
    "table5-tip": dict(
        description="the paper's tip-plug case: table 5 with a = 7.39e-5 m (lambda = 4.00)",
        table="Table 5 / Fig. 12",
        params=dict(E=20e9, nu=0.2, KIc=1.1e6, mu=0.05, Pw=2e6, l0=0.1, a=7.39e-5, Phi=0.2,
                    inlet="pressure", t_end=150.0),
    ),
    "fig6-mesh": dict(
        description="mesh study of fig. 6: table 3 rock and fluid (E=24 GPa, nu=0.2, "
                    "K_Ic=1 MPa m^0.5, mu=0.1 Pa s, phibar_0=0.2), Pw=2 MPa, a=0.01 mm, "
                    "l0=0.1 m, fixed elements of 0.01 m (vary --dx), to t = 70.1 s",
        table="Fig. 6",
        params=dict(E=24e9, nu=0.2, KIc=1e6, mu=0.1, Pw=2e6, l0=0.1, a=1e-5, Phi=0.2,
                    inlet="pressure", t_end=70.1, dx=0.01),
    ),
    "table5-leakoff": dict(
        description="table 5's entry case (lambda = 2.50, Phi = 0.2) with Carter leak-off "
                    "C_L = 5e-6 m/s^0.5 and a pump limit of 1e-4 m^2/s on the pressure inlet; "
                    "Griffith start (a closed crack cannot hold what Carter's law takes at "
                    "t -> 0); to t = 12000 s",
        table="Table 5 + leak-off (issue 12)",
        params=dict(E=20e9, nu=0.2, KIc=1.1e6, mu=0.05, Pw=2e6, l0=0.1, a=1.183e-4, Phi=0.2,
                    inlet="pressure", CL=5e-6, Qmax=1e-4, start="griffith", t_end=12000.0),
    ),
    "table2-screenout": dict(
        description="table 2's constant-rate KGD with particles (a = 50 um, lambda = 5.96, "
                    "Phi = 0.2) and Carter leak-off C_L = 3e-5 m/s^0.5: a tip screen-out; to "
                    "t = 2000 s",
        table="Table 2 + particles + leak-off (issue 12)",
        params=dict(_TABLE2_SLURRY, CL=3e-5),
    ),
    "table2-midplug": dict(
        description="the same with C_L = 1e-4 m/s^0.5 (efficiency ~0.27): the slurry "
                    "dehydrates half-way along the fracture, a mid plug; to t = 2000 s",
        table="Table 2 + particles + leak-off (issue 12)",
        params=dict(_TABLE2_SLURRY, CL=1e-4),
    ),
}

assert CASES["table1-griffith"]["params"]["KIc"] > _GRIFFITH_KIC


def names():
    return sorted(CASES)


def get(name):
    """The case's params (a copy); KeyError for an unknown name."""
    return dict(CASES[name]["params"])


def physical(name):
    """The case's SI inputs as a solver.params.Physical (its run keys, t_end, dx, ..., dropped)."""
    from dataclasses import fields

    from solver.params import Physical
    p = get(name)
    return Physical(**{f.name: p[f.name] for f in fields(Physical) if f.name in p})
