site_name: srcp
site_description: SRCP (CVPR 2026) as Gymnasium environments and a Stable-Baselines3 algorithm
docs_dir: docs
site_dir: site
strict: true
# The hook and the docs test's helpers are Python files, not pages to copy.
exclude_docs: |
  *.py

theme:
  name: material
  features:
    - navigation.sections
    - toc.integrate  # the table of contents in the left column: code blocks get its width
    - navigation.top
    - navigation.indexes
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/brightness-7
        name: dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/brightness-4
        name: light mode

hooks:
  - docs/gen_cli.py  # fills docs/cli.md from srcp_sb3.cli.build_parser
  - docs/gen_api.py  # the SRCP keyword table of docs/api/srcp_sb3.md, from the configs
  - docs/md_hooks.py  # <!-- include: FILE -->, and GitHub-style lists

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false  # the types are in the signatures
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            signature_crossrefs: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Environments: environments.md
  - Datasets:
      - datasets.md
      - Exploration agents: exploration.md
  - The agent: agent.md
  - Zero-shot evaluation: evaluation.md
  - CLI reference: cli.md
  - Sweeps on Ray: sweeps.md
  - Methods and fidelity:
      - Methods: methods.md
      - Fidelity to the authors' code: fidelity.md
      - Design reference: design.md
  - Benchmarks and results:
      - benchmarks/index.md
      - Environment throughput: benchmarks/env-throughput.md
      - Training speed: benchmarks/speed.md
      - Exploration data: benchmarks/exploration.md
      - "Zero-shot: SRCP, HILP, FB": benchmarks/zero-shot-small.md
      - Every method: benchmarks/methods.md
      - Pixels: benchmarks/pixels.md
      - Twins of the authors' agents: benchmarks/twin.md
      - "Stability of φ and ψ": benchmarks/stability.md
      - Soak: benchmarks/soak.md
  - Developer guide: developer.md
  - API reference:
      - srcp_gym: api/srcp_gym.md
      - srcp_sb3: api/srcp_sb3.md
      - srcp_sb3.common: api/common.md
  - Changelog: changelog.md
