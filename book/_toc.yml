format: jb-book
root: intro
parts:
  - caption: Segregation (DEM, regenerated)
    chapters:
      - file: fig02
      - file: fig03
      - file: fig04
      - file: fig05
      - file: fig06
  - caption: Layering (DEM, regenerated)
    chapters:
      - file: fig07
      - file: fig08
      - file: fig09
      - file: fig10
  - caption: Layering experiments
    chapters:
      - file: fig11
      - file: fig12
  - caption: The continuum model against DEM
    chapters:
      - file: fig13
      - file: fig14
      - file: fig15
      - file: fig16
      - file: fig17
      - file: fig18
      - file: table1
  - caption: Coarse-graining
    chapters:
      - file: fig19
  - caption: Numerics
    chapters:
      - file: accuracy
      - file: dem_accuracy
      - file: hard_cases
  - caption: Reference
    chapters:
      - file: api
