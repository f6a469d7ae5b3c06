# The documentation site: `make docs` builds it into site/ (strict: a warning fails the build).
# Pages under reference/, the tutorials, the reproduction and the changelog are generated at
# build time from the code and the shipped files by docs/_gen/hooks.py (see its docstring).
site_name: spacecoop
site_description: Free-floating dual-arm space robots grasping one target (Li et al., Sensors 2024)
site_url: ""
use_directory_urls: false  # site/index.html opens from the file system
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  _gen/
  scripts/
  studies/*/runs.parquet/
  studies/*/cases/
  tutorials/*.py
  tutorials/_*/
not_in_nav: |
  studies/*/study.md
  tunings/

theme:
  name: material
  font: false  # the system fonts: the site opens with no network
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - search.highlight

hooks:
  - docs/_gen/hooks.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - docs/_gen/griffe_names.py:SplitNames
            docstring_style: numpy
            docstring_options:
              # a dataclass documents its fields as Parameters of the class
              warn_unknown_params: false
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_if_no_docstring: false

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

# The nav. Pages of the other open issues join it when their files exist (the hook adds
# them: docs/robots.md, docs/tuning.md, docs/testing.md, docs/tutorials/1_*.py, 5_*.py);
# see OPTIONAL_PAGES in docs/_gen/hooks.py.
nav:
  - Home: index.md
  - Getting started:
      - Install and the two commands: guide/install.md
      - Running cases: guide/running.md
      - Viewer and animations: guide/viewer.md
      - Per-call dynamics: guide/percall.md
      - Your own control law: guide/own-law.md
      - Package layout: guide/layout.md
  - Tutorials:
      - tutorials/index.md
  - Concepts:
      - Free-floating kinematics and the GJM: concepts/kinematics.md
      - Closed-chain dynamics: concepts/closed-chain.md
      - Controllers: concepts/controllers.md
      - "pismc: projected AFISMC": laws/pismc.md
      - "tsismc: task-space ISMC": laws/tsismc.md
      - Long horizons: long_horizon.md
      - Studies: concepts/studies.md
  - Choices:
      - choices/index.md
      - Model: choices/model.md
      - Dynamics: choices/dynamics.md
      - Simulation: choices/simulation.md
      - Control: choices/control.md
      - Experiments: choices/experiments.md
  - Reference:
      - Case file: reference/case-file.md
      - System file: reference/system-file.md
      - Study file: reference/study-file.md
      - Tuning file: reference/tuning-file.md
      - Result file and run folder: reference/result-file.md
      - Command line: reference/cli.md
      - API: reference/api/index.md
  - Reproduction: reproduction.md
  - Validation and speed: validation.md
  - Changelog: changelog.md
