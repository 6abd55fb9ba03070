# The documentation site: `make docs` builds it into site/ (mkdocs build --strict); `mkdocs serve` shows it.
# The config, CLI, API and results pages are generated at build time (docs/hooks/gen_pages.py).
site_name: rsac_rl
site_description: R-SAC path planning for agricultural robots, built from TorchRL parts and configured with Hydra
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks/
hooks:
  - docs/hooks/mkdocs_hooks.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - search.highlight
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: info
    unrecognized_links: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Train and evaluate: tutorials/train-and-evaluate.md
      - Sweeps and grids: tutorials/sweeps-and-grids.md
      - Exploring trajectories: tutorials/exploring-trajectories.md
      - Bring your own field: tutorials/bring-your-own-field.md
      - Deploy on a robot: tutorials/deploy.md
      - Robots that steer: tutorials/steering-robots.md
  - How-to:
      - Cluster launchers: how-to/cluster-launchers.md
      - Resume and reuse: how-to/resume-and-reuse.md
      - The safety shield: how-to/shield.md
      - Speed tips: how-to/speed.md
      - Gymnasium and Stable-Baselines3: how-to/gymnasium.md
  - Reference:
      - CLIs: reference/cli.md
      - Config keys: reference/config.md
      - What a run writes: reference/outputs.md
      - The environment: reference/environment.md
      - Code layout: reference/layout.md
      - Python API:
          - reference/api/index.md
          - envs: reference/api/envs.md
          - fields: reference/api/fields.md
          - planning: reference/api/planning.md
          - models: reference/api/models.md
          - algorithms: reference/api/algorithms.md
          - data: reference/api/data.md
          - training: reference/api/training.md
          - evaluation: reference/api/evaluation.md
          - safety: reference/api/safety.md
          - deploy: reference/api/deploy.md
          - analysis: reference/api/analysis.md
          - cli: reference/api/cli.md
  - Results:
      - results/index.md
      - Tables of the latest make paper: results/paper-tables.md
      - The paper's experiments: results/paper-experiments.md
      - Beyond the paper: results/beyond-the-paper.md
      - A policy good on its own: results/policy-alone.md
      - Issue 15 grids: results/issue-15.md
      - Speed: results/speed.md
      - Results index: results/files.md
  - The paper's claims: claims.md
  - Changelog: changelog.md
