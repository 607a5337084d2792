# The documentation site: .venv/bin/pip install -e '.[docs]' && .venv/bin/mkdocs serve
# (or: .venv/bin/mkdocs build --strict, as .ci/run does). The API pages under docs/api/
# and the "API reference" nav below are generated: .venv/bin/python docs/_scripts/gen_api_pages.py
site_name: ramrl
site_description: >-
  Reinforcement learning with Relocatable Action Models (Leffler, Littman & Edmunds,
  AAAI 2007): RAM-Rmax, Rmax, Q-learning, the paper's environments and reproductions.
docs_dir: docs
strict: true
exclude_docs: |
  /_scripts/

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.suggest

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.details
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_submodules: false
            members_order: source
            filters: ["!^_[^_]"]
            heading_level: 2
            show_root_heading: false
            show_root_toc_entry: false
            show_source: false
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_if_no_docstring: true
            summary: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Architecture: architecture.md
  - Guides:
      - Reproducing the paper: reproduction.md
      - Learning problems and bounds: learning-problems.md
      - The robot: robot.md
      - Learned types: learned-types.md
      - Transfer and change detection: transfer.md
      - Experiments: experiments.md
      - Reliability: reliability.md
      - Grid-world layouts: layouts.md
      - Performance: performance.md
      - Scaling study: scaling.md
  # BEGIN api nav (docs/_scripts/gen_api_pages.py)
  - API reference:
      - api/index.md
      - Package:
          - ramrl: api/ramrl.md
      - Models (layer 0-1):
          - ramrl.bounds: api/ramrl.bounds.md
          - ramrl.errors: api/ramrl.errors.md
          - ramrl.mdp: api/ramrl.mdp.md
          - ramrl.ram: api/ramrl.ram.md
      - Planning (layer 2):
          - ramrl.planning: api/ramrl.planning.md
          - ramrl.planning.evaluation: api/ramrl.planning.evaluation.md
          - ramrl.planning.incremental: api/ramrl.planning.incremental.md
          - ramrl.planning.iterative: api/ramrl.planning.iterative.md
          - ramrl.planning.kernels: api/ramrl.planning.kernels.md
          - ramrl.planning.solvers: api/ramrl.planning.solvers.md
      - Environments (layer 3):
          - ramrl.envs: api/ramrl.envs.md
          - ramrl.envs.combination_lock: api/ramrl.envs.combination_lock.md
          - ramrl.envs.generate: api/ramrl.envs.generate.md
          - ramrl.envs.gridworld: api/ramrl.envs.gridworld.md
          - ramrl.envs.layout: api/ramrl.envs.layout.md
          - ramrl.envs.registration: api/ramrl.envs.registration.md
          - ramrl.envs.robot: api/ramrl.envs.robot.md
          - ramrl.envs.wrappers: api/ramrl.envs.wrappers.md
      - Agents, testing, analysis (layer 4):
          - ramrl.agents: api/ramrl.agents.md
          - ramrl.agents.base: api/ramrl.agents.base.md
          - ramrl.agents.explorer: api/ramrl.agents.explorer.md
          - ramrl.agents.met_ram_rmax: api/ramrl.agents.met_ram_rmax.md
          - ramrl.agents.q_learning: api/ramrl.agents.q_learning.md
          - ramrl.agents.ram_rmax: api/ramrl.agents.ram_rmax.md
          - ramrl.agents.rmax: api/ramrl.agents.rmax.md
          - ramrl.agents.type_model: api/ramrl.agents.type_model.md
          - ramrl.analysis: api/ramrl.analysis.md
          - ramrl.analysis.maze_plot: api/ramrl.analysis.maze_plot.md
          - ramrl.analysis.plots: api/ramrl.analysis.plots.md
          - ramrl.testing: api/ramrl.testing.md
          - ramrl.testing.agent_checks: api/ramrl.testing.agent_checks.md
          - ramrl.testing.env_checks: api/ramrl.testing.env_checks.md
      - Experiments (layer 5):
          - ramrl.experiments: api/ramrl.experiments.md
          - ramrl.experiments.backends: api/ramrl.experiments.backends.md
          - ramrl.experiments.config: api/ramrl.experiments.config.md
          - ramrl.experiments.preflight: api/ramrl.experiments.preflight.md
          - ramrl.experiments.runner: api/ramrl.experiments.runner.md
          - ramrl.experiments.sample_complexity: api/ramrl.experiments.sample_complexity.md
          - ramrl.experiments.seeding: api/ramrl.experiments.seeding.md
          - ramrl.experiments.storage: api/ramrl.experiments.storage.md
          - ramrl.experiments.sweep: api/ramrl.experiments.sweep.md
      - Studies (layer 6):
          - ramrl.studies: api/ramrl.studies.md
          - ramrl.studies.figure4: api/ramrl.studies.figure4.md
          - ramrl.studies.figure5: api/ramrl.studies.figure5.md
          - ramrl.studies.grid_scaling: api/ramrl.studies.grid_scaling.md
          - ramrl.studies.learned_types: api/ramrl.studies.learned_types.md
          - ramrl.studies.lower_bounds: api/ramrl.studies.lower_bounds.md
          - ramrl.studies.robot_resolution: api/ramrl.studies.robot_resolution.md
          - ramrl.studies.transfer: api/ramrl.studies.transfer.md
      - Command line (layer 7):
          - ramrl.cli: api/ramrl.cli.md
          - ramrl.cli.bounds: api/ramrl.cli.bounds.md
          - ramrl.cli.experiments: api/ramrl.cli.experiments.md
          - ramrl.cli.generate: api/ramrl.cli.generate.md
          - ramrl.cli.main: api/ramrl.cli.main.md
          - ramrl.cli.models: api/ramrl.cli.models.md
          - ramrl.cli.reproduce: api/ramrl.cli.reproduce.md
  # END api nav
