# The documentation site: `mkdocs build --strict -f docs/mkdocs.yml` (any warning fails the
# build; .ci/run builds it). The generated pages (reference/*) are written at build time by
# docs/reference/generate.py from the code itself: the problem-file schema from the pydantic
# models, the CLI from click, the records from records made by the package.
site_name: rbrc-cosim
site_description: Reliability-based robust control of uncertain structures, with FMU co-simulation
docs_dir: .
site_dir: ../build/site
theme:
  name: material
  features: [navigation.sections, content.code.copy]
exclude_docs: |
  mkdocs.yml
  reference/generate.py
  examples/
hooks:
  - reference/generate.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [..]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
nav:
  - Home: readme.md
  - Findings index: index.md
  - Tutorials:
      - Example 1 end to end: tutorials/example1.md
      - Your own building: tutorials/own-building.md
      - A lab's record to a redesign: tutorials/lab-record.md
      - Your own FMU in the loop: tutorials/own-fmu.md
  - Reference:
      - Problem file: reference/problem-file.md
      - Command line: reference/cli.md
      - Records: reference/records.md
      - Python API: reference/api.md
  - Guides:
      - The CLI in depth: cli.md
      - The Python API in depth: api.md
      - Architecture: architecture.md
      - Computation: computation.md
      - Results: results.md
  - Findings:
      - Example 1: findings/example1.md
      - Example 2 (AMD benchmark): findings/example2-amd-benchmark.md
      - Co-simulation: findings/cosimulation.md
      - Validation: findings/validation.md
      - Identification: findings/identification.md
      - Scaling: findings/scaling.md
      - Your own structure: findings/own-structure.md
      - Against LQG and H2: findings/controller-comparison.md
