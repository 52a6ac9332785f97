# The documentation site: mkdocs-material + mkdocstrings[python].
# Build it with `bash .ci/docs` (into target/site/, `mkdocs build --strict`:
# any warning fails the build). Needs `pip install ".[docs]"`.
site_name: pneuctl
site_description: Independent force and stiffness control of pneumatic actuators
site_dir: target/site
docs_dir: docs
strict: true
# The griffe extension beside the pages is build code, not a page.
exclude_docs: |
  *.py

theme:
  name: material
  font: false            # no web fonts fetched by the pages: the site reads offline
  features:
    - content.code.copy
    - navigation.sections

nav:
  - Home: index.md
  - The model: model.md
  - Controllers: controllers.md
  - "Tutorial: your own kHz loop": tutorial.md
  - "Running on a bench": bench.md
  - Experiments: experiments.md
  - "Fitting to a bench": fit.md
  - "Identification, closed loop": identify.md
  - Contact study: contact.md
  - Contact analysis: contact-analysis.md
  - "Contact against MuJoCo": mujoco-contact.md
  - "Objects are data": data.md
  - "Interoperability: gymnasium, python-control": interop.md
  - Sweeps on any executor: sweep.md
  - "MuJoCo: the cylinder plugin": mujoco.md
  - Deploying the controller: deploy.md
  - Benchmarks: benchmarks.md
  - Inside pneuctl: inside.md
  - API reference: api.md

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

extra_javascript:
  - javascripts/mathjax.js
  # The pages typeset their equations with MathJax, loaded by the reader's
  # browser; building the site fetches nothing.
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          # Static analysis of the source tree: griffe reads the hand-written
          # stub python/pneuctl/_core.pyi for the compiled module, so the
          # reference needs no build of the Rust extension.
          paths: [python]
          options:
            extensions:
              - docs/griffe_new_as_init.py:NewAsInit
              - docs/griffe_composed_docs.py:ComposedDocs
            merge_init_into_class: true
            docstring_style: google
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: true
            docstring_options:
              # simulate_batch's docstring documents grouped arguments
              # ("k, phi:", "x_ref, f_ref, k_ref:"), which the Google style
              # cannot name one by one; warned about, the build would fail.
              warn_unknown_params: false
              warn_missing_types: false
