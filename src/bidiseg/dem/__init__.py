"""DEM regeneration with LAMMPS: declarative scenes (:mod:`.scene`), particle placement (:mod:`.place`),
deck assembly from a scene's effects only (:mod:`.deck`), the chunked, restartable run (:mod:`.worker`,
:mod:`.run`) and the catalogue of the paper's runs at each fidelity tier (:mod:`.catalogue`)."""
