"""bidiseg — replication package for Gamble, Webb, Gray & Johnson (JFM 2026),
"Reversed, suppressed and layered granular segregation at large particle size ratios".

Modules follow the paper's concepts: :mod:`model` (§5 fluxes and flow dependence),
:mod:`steady` (eq 5.15 + 4.11, exact solver), :mod:`shooting` (the paper's shooting method, 4.13–4.15),
:mod:`transient` (eq 4.8–4.9), :mod:`fitting` (§6, Table 1), :mod:`paper` (published values),
:mod:`coarse` (Appendix B), :mod:`layers` (§3.1), :mod:`rdf` (eq 3.1), :mod:`data` (the archive),
:mod:`dem` (LAMMPS scenes).
"""

__version__ = "0.1.0"
