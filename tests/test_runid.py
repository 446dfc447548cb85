"""RunId: one name for a run, shared by Table 2 and the registries of deviations."""

import pytest

from bidiseg import paper
from bidiseg.dem import catalogue
from bidiseg.runid import RunId, listed


@pytest.mark.parametrize("run,text", [(RunId(6, 25, 0.4), "R6_theta25_phibar0.4"), (RunId(4, 25), "R4_theta25"),
                                      (RunId(6, Phi=0.63), "R6_Phi0.63"), (RunId(5.2, 23, 0.7), "R5.2_theta23_phibar0.7")])
def test_str_and_parse_round_trip(run, text):
    assert str(run) == text and RunId.parse(text) == run


@pytest.mark.parametrize("text", ["theta25_R6", "R6_theta25_theta23", "R6_foo1", "R6_thetax", ""])
def test_parse_rejects_what_is_not_a_run(text):
    with pytest.raises(ValueError):
        RunId.parse(text)


def test_matches_compares_floats_within_tolerance_and_none_only_with_none():
    assert RunId(6, 25, 0.1 + 0.2).matches(RunId(6, 25, 0.3))
    assert not RunId(6, 25, 0.3).matches(RunId(6, 25, 0.31))
    assert not RunId(6, 25).matches(RunId(6, 25, 0.4))  # a series is not one of its runs
    assert not RunId(6, Phi=0.63).matches(RunId(6, 25, 0.63))  # a Lees-Edwards Phi is not a phibar
    assert RunId(4, 25).intruder and not RunId(4, 25, 0.8).intruder and not RunId(6, Phi=0.6).intruder


def test_table2_and_the_deviation_registries_are_keyed_by_run():
    assert all(isinstance(r, RunId) for r in paper.TABLE2)
    assert RunId(4, 25) in paper.TABLE2 and RunId(3, 23, 0.7) in paper.TABLE2  # an intruder; (R, theta, phibar)
    assert sum(r.intruder for r in paper.TABLE2) == 8
    for registry in (catalogue.KNOWN_DEVIATIONS, catalogue.CLAIM_DEVIATIONS):
        for tier, entries in registry.items():
            runs = [k if isinstance(k, RunId) else k[1] for k in entries]
            assert all(isinstance(r, RunId) for r in runs), tier
    assert all(r.theta is None and r.Phi is not None for (claim, r) in catalogue.CLAIM_DEVIATIONS["mini"]
               if "g(r)" in claim or "Φ" in claim or "chains" in claim)  # no Phi in the phibar slot
    assert sorted(catalogue.deviations("mini", 3, 25)) == [0.7, 0.8, 0.9]


def test_listed_is_the_one_phibar_match():
    known = {0.7: "transient", 0.8: "not steady"}
    assert listed(0.7000000000001, known) == "transient" and listed(0.75, known) is None
    assert listed(0.8, {}) is None
