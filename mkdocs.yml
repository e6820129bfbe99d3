# The documentation site: `mkdocs build --strict` (warnings are errors), offline. Pages are Markdown in docs/;
# the config reference's tables are generated from the schema at build time (docs/_hooks/config_reference.py).
site_name: edrm
site_description: Simulation and robust task-space control of electrically driven robot manipulators
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false
exclude_docs: |
  _hooks/
  make_figures.py
not_in_nav: |
  design.md
theme:
  name: material
  font: false          # no web fonts: the site builds and reads offline
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - docs/_hooks/config_reference.py
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [docs]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            docstring_options:
              warn_missing_types: false   # the signatures carry the types; the docstrings need not repeat them
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The paper, reproduced: paper.md
  - Concepts:
      - The plant: concepts/plant.md
      - The controller and its realisation: concepts/controller.md
      - The reference model: concepts/reference-model.md
      - The metrics: concepts/metrics.md
      - Voltage limits and anti-windup: concepts/anti-windup.md
  - How-to:
      - Your own scenario: howto/scenario.md
      - Any arm from a URDF: howto/urdf-arms.md
      - An independent plant (MuJoCo): howto/mujoco-plant.md
      - Animations: howto/animate.md
      - Your own controller: howto/controller.md
      - Monte Carlo studies: howto/monte-carlo.md
      - Parameter sweeps: howto/sweeps.md
      - Comparing controllers: howto/compare.md
      - Tuning gains over sampled plants: howto/tune.md
      - The design page in the browser: howto/app.md
  - Command line: cli.md
  - Benchmarks: benchmarks.md
  - Config reference: config.md
  - API reference:
      - edrm: api/edrm.md
      - edrm.control: api/control.md
      - edrm.models: api/models.md
      - edrm.simulation: api/simulation.md
      - edrm.plants: api/plants.md
      - edrm.studies: api/studies.md
      - edrm.analysis: api/analysis.md
      - edrm.trajectories: api/trajectories.md
      - edrm.config: api/config.md
      - edrm.plotting: api/plotting.md
      - edrm.app: api/app.md
      - edrm.errors: api/errors.md
