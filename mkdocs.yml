site_name: aphi
site_description: Aerial physical interaction with quadrotors through IDA-PBC
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Foundations:
      - Conventions and frames: conventions.md
      - Derivations: derivations.md
      - Where each equation lives: equations.md
  - Experiments:
      - hover-push: hover-push.md
      - estimation: estimation.md
      - ceiling: ceiling.md
      - robustness and sweeps: robustness.md
      - variable impedance: variable-impedance.md
      - faults: faults.md
      - "controllers: IDA-PBC and INDI": controllers.md
  - Flight stack:
      - Realistic stack: realistic-stack.md
      - Actuator compensation: actuator_compensation.md
  - Using aphi:
      - Your own robot: own-robot.md
      - Command line: usage.md
      - Sweeps on Dask: dask.md
      - "Designing gains: aphi design": design.md
      - Log schema: log-schema.md
      - ROS 2 bags: rosbag.md
      - Performance: performance.md
      - Dependencies and layout: dependencies.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            extensions:
              - docs/scripts/griffe_docstrings.py:ReSTDocstrings
            show_source: false
            show_signature_annotations: true
            separate_signature: true
markdown_extensions:
  - tables
  - admonition
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
extra_javascript:
  - assets/katex/katex.min.js
  - assets/katex/auto-render.min.js
  - assets/katex/render.js
extra_css:
  - assets/katex/katex.min.css
exclude_docs: |
  scripts/
