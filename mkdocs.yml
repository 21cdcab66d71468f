site_name: ambient
site_description: >-
  Controller design for systems on manifolds in ambient Euclidean coordinates
  (Chang, CDC 2017).
docs_dir: docs
site_dir: site
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

# hooks.py runs every page's Python code and adds the figures it saves to the site.
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py
watch:
  - ambient
  - benchmarks/README.md

theme:
  name: material
  features:
    - navigation.sections
    - navigation.footer
    - content.code.copy

# Adding a page: write docs/<path>.md and add one line here. Its Python blocks run in the build
# and in tests/test_docs.py; the PNGs they save are its figures. A new namespace ambient.X also
# needs docs/api/X.md with '::: ambient.X' and one '::: ambient.X.name' per export (tested).
nav:
  - Getting started: index.md
  - The method: method.md
  - Tutorials:
      - Your own manifold: tutorials/custom-manifold.md
      - Design on the rigid body: tutorials/rigid-body-design.md
      - Monte-Carlo verification: tutorials/monte-carlo.md
      - Attitude estimation: tutorials/estimation.md
      - Output feedback: tutorials/output-feedback.md
      - The quadrotor: tutorials/quadrotor.md
  - API reference:
      - ambient: api/ambient.md
      - ambient.rigid_body: api/rigid_body.md
      - ambient.spherical_pendulum: api/spherical_pendulum.md
      - ambient.quadrotor: api/quadrotor.md
      - ambient.estimation: api/estimation.md
      - ambient.experiments: api/experiments.md
      - ambient.so3: api/so3.md
      - ambient.sphere: api/sphere.md
      - ambient.plot: api/plot.md
  - Benchmarks: benchmarks.md

plugins:
  - search
  - autorefs
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null  # the docstrings are markdown already
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            members_order: source
            heading_level: 3
            filters: ["!^_", "^__call__$"]
            show_if_no_docstring: true

markdown_extensions:
  - admonition
  - attr_list
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [!relative $config_dir]
      check_paths: true
  - toc:
      permalink: true
