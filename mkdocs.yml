# The documentation site: `python -m pip install -e '.[docs]' && mkdocs build --strict` (warnings fail the build).
site_name: cosim
site_description: Fixed-step FMI 2.0/3.0 co-simulation of multi-axis servo controllers against XY-table plant FMUs
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  *.ipynb
  hooks.py
hooks:
  - docs/hooks.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
nav:
  - Home: index.md
  - Python API: python.md
  - Command line: cli.md
  - Guides:
      - Controllers: controllers.md
      - Bring your own FMU: own-fmu.md
      - Vendor systems: vendor.md
      - The plant model: plant.md
      - Identifying a plant: identify.md
      - Tuning the controller: tune.md
      - Run health: run-health.md
      - Circular test: circular-test.md
      - Sweeps: sweep.md
      - Reference cases in CI: check.md
      - Reliability: reliability.md
      - Mistakes caught up front: mistakes.md
      - Building FMUs: building-fmus.md
      - Speed and memory: fast-path.md
  - Reference:
      - Plant numbers and scenarios: reference.md
      - API reference: api.md
      - Repository layout: layout.md
