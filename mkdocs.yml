site_name: CrossLift
site_description: Feature-aligned cross fields and quad meshes for triangle meshes, guided by 2D images
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - search.suggest

hooks:
  - docs/hooks/references.py
  - docs/hooks/cli_help.py

exclude_docs: |
  hooks/

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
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
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: false
            separate_signature: true
            merge_init_into_class: true

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - tutorials/index.md
      - Your first remesh: tutorials/first-remesh.md
      - Drawing your own guidance in the studio: tutorials/studio.md
      - Blender: tutorials/blender.md
      - A batch on Ray: tutorials/batch-ray.md
      - Priors from image models and APIs: tutorials/priors.md
      - Textures and attributes: tutorials/textures-attributes.md
      - Big scans: tutorials/big-scans.md
  - Commands:
      - commands/index.md
      - info: commands/info.md
      - render: commands/render.md
      - field: commands/field.md
      - quad: commands/quad.md
      - eval: commands/eval.md
      - run: commands/run.md
      - demo: commands/demo.md
      - studio: commands/studio.md
      - batch: commands/batch.md
  - Python API:
      - api/index.md
      - Pipeline: api/pipeline.md
      - Meshes: api/mesh.md
      - Views: api/views.md
      - Priors: api/priors.md
      - Field: api/field.md
      - Quads: api/quad.md
      - Evaluation: api/evaluate.md
      - Files: api/io.md
  - File formats: formats.md
  - Architecture: architecture.md
  - Choices where the paper is silent: choices.md
  - Benchmarks: benchmarks.md
  - "Alignment: where the field leaves the layout": alignment.md
  - Changelog: changelog.md
