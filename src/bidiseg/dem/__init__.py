"""DEM regeneration with LAMMPS: declarative scenes (:mod:`.scene`) whose flow is one of the kinds in
:mod:`.flows` behind the :class:`.flow.Flow` interface, the grain species (:mod:`.species`), particle placement
(:mod:`.place`), deck assembly from a scene's effects only (:mod:`.deck`), the chunked, restartable run
(:mod:`.worker`, :mod:`.run`) and the catalogue of the paper's runs at each fidelity tier (:mod:`.catalogue`)."""
