"""Values published in the paper, keyed as the paper states them.

``TABLE1`` is Table 1 (fitted flux parameters); ``TABLE2`` is Appendix A, Table 2 (inclined-plane DEM runs).
Nothing here is computed: these are the numbers to compare against.
"""

from __future__ import annotations

from .runid import RunId

#: Table 1: fitted parameters of the cubic (5.13) and quintic (5.14) flux functions.
TABLE1: dict[tuple[int, str], dict[str, float]] = {
    (3, "cubic"): {"A": 0.132, "phi_n": 1.28},
    (6, "cubic"): {"A": 0.310, "phi_n": 0.597},
    (3, "quintic"): {"B1": 0.600, "B2": 1.14, "B3": -2.94, "B4": 2.66},
    (6, "quintic"): {"B1": 0.600, "B2": 0.632, "B3": -3.61, "B4": 4.75},
}

#: Dimensionless diffusion coefficient used throughout §5–6 (after Maguire et al. 2024).
D0 = 0.04

#: Fit-point spacing in units of d^s (§6): 3 d^s at R = 3, 5 d^s at R = 6.
FIT_SPACING = {3: 3.0, 6: 5.0}

#: Mass of flowing grains per unit planar area, in rho_* d^s (Table 2 caption).
MASS_PER_AREA = 60.0

#: Appendix B coarse-graining widths (in d^s, for a size ratio R): fine 0.2 d^s, broad 0.8 d^l.
C_FINE = 0.2


def c_broad(R: float) -> float:
    """Broad coarse-graining width 0.8 d^l in units of d^s (Appendix B)."""
    return 0.8 * R


PHIBARS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)

#: §6: Table 1's parameters are fitted to the 25-degree profiles only; the 23 and 27 degree runs (figure 17) test them
FIT_THETA = 25

#: Appendix A, Table 2: every inclined-plane run, as a :class:`~bidiseg.runid.RunId` (R, theta in degrees, phibar);
#: phibar = None stands for 1^- (a single intruder).  In the order of the paper's table.
TABLE2: tuple[RunId, ...] = tuple(RunId(R, theta, pb) for R, pb, theta in (
    ((2, 0.7, 25),)
    + tuple((R, pb, 25) for R in (3, 6) for pb in PHIBARS)
    + ((4, 0.8, 25), (4, 0.9, 25), (4, None, 25), (5, 0.8, 25), (7, 0.5, 25), (7, 0.6, 25))
    + tuple((R, 0.7, 25) for R in (5.2, 5.4, 5.6))
    + tuple((R, None, 25) for R in (3.6, 3.8, 4, 4.2, 4.4, 4.6, 4.8))
    + tuple((3, pb, 23) for pb in (0.2, 0.4, 0.7))
    + tuple((3, pb, 27) for pb in (0.3, 0.6, 0.8))
    + tuple((6, pb, 23) for pb in (0.1, 0.2, 0.9))
    + tuple((6, pb, 27) for pb in (0.2, 0.5, 0.7))
))

#: Figure 3: the size ratios shown at phibar = 0.7 and 25 degrees ("R = 2 to R = 7"; §2.2 describes R = 4, 5 and 7,
#: which Table 2 does not list at 0.7)
FIGURE3_R = (2, 3, 4, 5, 5.2, 5.4, 5.6, 6, 7)

#: Lees–Edwards runs (§3.2, Appendix A): R = 6, phi_s = 0.5, solids fraction Phi.
LEES_EDWARDS_PHI = (0.54, 0.57, 0.60, 0.63)

#: Figure 2(b): the dashed line "phi^s = 0.62" separating small- from large-particle surfaces at R = 6
FIG2_DASHED = 0.62

#: §3.1 layering ranges of local phi_s, by R.
LAYERING_RANGE = {6: (0.28, 0.86), 3: (0.32, 0.76)}

#: §2.1, the inclined-plane set-up: linear spring-dashpot with static friction, restitution epsilon, binary
#: collision time t_c (in (d^s/g)^1/2), friction mu_c, k_t = 2/7 k_n, gamma_t = 0.5 gamma_n, time step t_c/50,
#: 10 % polydispersity either side of each mean diameter, periodic boxes of 12-36 d^l (x) by 8-10 d^l (y)
SECTION_2_1 = {"epsilon": 0.8, "t_c": 0.005, "mu_c": 0.5, "kt_over_kn": 2.0 / 7.0, "gt_over_gn": 0.5,
               "steps_per_tc": 50, "polydispersity": 0.1, "Lx_dl": (12, 36), "Ly_dl": (8, 10)}

#: §3.2, the Lees-Edwards box: t_c = 0.00125 / gammadot, L = 48 x 10 x 12 d^l, large grains monodisperse
SECTION_3_2 = {"tc_gammadot": 0.00125, "L_dl": (48, 10, 12)}
