# The documentation site: `pip install -e .[docs]` then `mkdocs build --strict` (CI, .ci/run) or
# `mkdocs serve`. The reference pages (docs/reference/) are rendered from the docstrings by
# mkdocstrings-python (numpy style); docs/options.md and docs/columns.md are generated from the
# option schema and the output declarations (tests/test_options.py, tests/test_docs_site.py).
site_name: taichi-launch
site_description: Launcher-ascent 6-DOF simulator for large Monte Carlo campaigns
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: true
theme:
  name: material
  font: false          # no Google fonts: the site works offline
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - scripts/docs_hooks.py
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true
            line_length: 100
nav:
  - Home: index.md
  - Guide:
      - Using the Python API: guide.md
      - Campaign files: campaigns.md
      - Options: options.md
      - Output columns: columns.md
      - File formats: formats.md
      - Reports: report.md
      - Uncertainty quantification: uq.md
      - Chapter 6 campaigns: chapter6.md
      - Performance: performance.md
      - Architecture: architecture.md
  - Reference:
      - api: reference/api.md
      - setup and options: reference/setup.md
      - results: reference/results.md
      - campaign: reference/campaign.md
      - report and statistics: reference/report.md
      - export and compare: reference/export.md
      - loaders: reference/inputs.md
      - models: reference/models.md
  - Models:
      - models/actuator.md
      - models/aero.md
      - models/airflow.md
      - models/atmosphere.md
      - models/attitude.md
      - models/dynamics.md
      - models/events.md
      - models/frames.md
      - models/gravity.md
      - models/guidance.md
      - models/loads.md
      - models/mass.md
      - models/quaternion.md
      - models/rail.md
      - models/rng.md
      - models/table.md
      - models/thrust.md
      - models/turbulence.md
      - models/wind.md
extra:
  generator: false     # no "Made with Material" link
