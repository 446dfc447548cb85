format: jb-book
root: intro
parts:
  - caption: The continuum model
    chapters:
      - file: fig13
      - file: fig18
      - file: table1
  - caption: Numerics
    chapters:
      - file: accuracy
      - file: hard_cases
