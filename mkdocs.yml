# The documentation site: `mkdocs build --strict` (docs/docs-site.md). Built from docs/ and the
# docstrings; no network needed at build time (a theme that ships with MkDocs, no fonts fetched).
site_name: blocksim
site_description: Block diagrams in YAML, compiled into one fast multi-rate simulation
docs_dir: docs
site_dir: site
strict: true

theme:
  name: readthedocs
  navigation_depth: 3
  highlightjs: false      # the theme would load highlight.js from a CDN; Pygments colours the code instead

nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - How-to:
      - Write a new block type: howto-new-block.md
      - Build this site: docs-site.md
  - Reference:
      - Diagram format: diagram-format.md
      - Blocks: blocks.md
      - Command line: cli.md
      - Python API: api.md
      - Metrics: metrics.md
      - Training: training.md
      - Architecture: architecture.md
      - Engine: engine.md
      - Security: security.md
  - Case study:
      - CRH5 traction rectifier: crh5.md
  - Results:
      - PI baseline: results-pi.md
      - DRL against PI: results.md
  - Research notes: notes/index.md

# The dated records are reached from notes/index.md, not listed in the nav one by one.
not_in_nav: |
  /notes/2*.md
# The intros are the first part of results*.md, which the results scripts write; not pages.
exclude_docs: |
  *.intro.md

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
  - codehilite:
      noclasses: true     # colours inline, so no style sheet is needed
      guess_lang: false
  - admonition

hooks:
  - scripts/mkdocs_hooks.py

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            extensions:
              - scripts/griffe_roles.py:SphinxRoles
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_bases: true
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            filters: ["!^_"]
            heading_level: 3
