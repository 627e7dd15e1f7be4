site_name: planboot
site_description: Bootstrapping motor skill learning with motion planning (Abbatematteo, Rosen et al.)
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
    - search.highlight

nav:
  - Home: index.md
  - Quick start: quickstart.md
  - The paper's tasks: tasks.md
  - Concepts: concepts.md
  - "Tutorial: your own robot and object": tutorial.md
  - The run directory: run-directory.md
  - Reproducing the paper:
      - planboot reproduce: reproduce.md
      - The 20-seed summary: reproduction/summary.md
      - How it was made: reproduction/COMMAND.md
      - "FrankaKitchen, 5 seeds": reproduction_kitchen/summary.md
      - "FrankaKitchen: how it was made": reproduction_kitchen/COMMAND.md
      - "The λ0 sweep (microwave)": sweeps/lambda0/sweep.md
  - Scenes that vary: varied.md
  - Engines and suites: engines.md
  - Meta-World:
      - "Meta-World v3: a Cartesian hand": metaworld.md
      - "Meta-World: how it was made": reproduction_metaworld/COMMAND.md
      - "Meta-World: summary": reproduction_metaworld/summary.md
  - Against standard RL and noise: baselines.md
  - Running on your robot:
      - The chain, and the robot interface: robot.md
      - Demonstrations from ROS bags: bag_import.md
      - Trajectories and DMPs out: export.md
      - "The hardware protocol (stand-in robot)": hardware_protocol/README.md
  - The random baselines' sweep: random_baselines.md
  - Reference:
      - Task file: reference/task-file.md
      - Command line: reference/cli.md
      - Python API: reference/api.md
  - Reliability: RELIABILITY.md
  - Benchmarks: benchmarks.md
  - Code layout and what is not here yet: layout.md

# hooks.py generates the reference pages; it is not a page itself
# checkpoints/: a reproduction published part-way (scripts/publish_reproduction.py --partial)
# carries its unfinished runs' checkpoints to resume from; resume state, not pages
exclude_docs: |
  hooks.py
  griffe_roles.py
  hardware_protocol/summary.md
  __pycache__/
  checkpoints/

hooks:
  - docs/hooks.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            extensions:
              - docs/griffe_roles.py:SphinxRoles
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
            separate_signature: true
            show_signature_annotations: true
