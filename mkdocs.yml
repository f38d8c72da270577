site_name: bayeskino
site_description: Bayesian learning from demonstration with kinodynamic motion planning for robot arms
repo_name: bayeskino
strict: true
exclude_docs: |
  build.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The pipeline: pipeline.md
  - Segmenting your own recordings: segmenting.md
  - Scenes and mesh obstacles: scenes.md
  - Conventions: conventions.md
  - Robots and your own arm: robots.md
  - Evaluation protocol: evaluation.md
  - The paper's equations: equations.md
  - Performance: performance.md
  - Extending: extending.md
  - Tutorials:
      - Demonstrations: tutorials/01_demonstrations.ipynb
      - HSMM segmentation: tutorials/02_hsmm_segmentation.ipynb
      - CNMP primitives: tutorials/03_cnmp_primitives.ipynb
      - Planning in a custom scene: tutorials/04_planning.ipynb
      - Reproducing the evaluation: tutorials/05_evaluation.ipynb
      - Real recordings: tutorials/06_real_recordings.ipynb
  - API reference:
      - Containers: api/containers.md
      - Demonstrations: api/demos.md
      - HSMM: api/hsmm.md
      - Primitives: api/primitives.md
      - Robot: api/robot.md
      - Planning: api/planning.md
      - Timing and simulation: api/timing_sim.md
      - Pipeline and evaluation: api/pipeline.md
plugins:
  - search
  - mkdocs-jupyter:
      execute: false
      include: ["*.ipynb"]
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
